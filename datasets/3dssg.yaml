# 3DSSG scene-graph prediction on the RIO10 subset of 3RScan (ALGORITHMS.md §7).
# Adapter: relags/datasets/threedssg.py. Metrics: relags/eval/recall.py, relags/eval/matching.py.
name: 3dssg
layout: |
  <root>/3DSSG_subset/relationships_{train,validation,test}.json   the 3DSSG subset, as downloaded:
                                        {"scans": [{"scan", "split", "objects": {"12": "floor", ...},
                                        "relationships": [[subject:int, object:int, predicate_id:int, name]]}]};
                                        a scan has one entry per split: all are merged
  <root>/3DSSG_subset/relationships.txt the 27 predicates predicate_id indexes (none first, no final
                                        newline): ids are decoded ONLY with this file, checked to be
                                        the subset's 27 (a longer list is the full release's: refused)
  (also <root>/ or <root>/3DSSG/ instead of 3DSSG_subset/; a relationships.json there is read the
   same way, with the relationships.txt beside it)
  <root>/objects.json | 3DSSG_subset/ | 3DSSG/   optional (full release): object labels when the
                                        relationship entries carry no "objects"
  <root>/<scan_id>/labels.instances.annotated.v2.ply             3RScan, vertex property `objectId`
  <root>/<scan_id>/model/point_cloud/iteration_<n>/point_cloud.ply   trained Gaussians (3DGS output in model/)
  <root>/<scan_id>/model/cameras.json | source/sparse/0 | sparse/0   cameras (COLMAP names frame-000000.color.jpg)
  <root>/<scan_id>/source/language_features/                     LangSplat: frame-000000_s.npy / _f.npy
  Object labels are matched to the 160 classes case-insensitively; objects whose label is not
  among them are left out. Unannotated pairs of evaluated objects count as `none`.
download: |
  3DSSG_subset.zip (3DSSG project page)           -> <root>/3DSSG_subset/ unchanged
  3RScan scans (3RScan download script) <scan_id>/ -> <root>/<scan_id>/ (labels.instances.annotated.v2.ply;
                                                     sequence.zip images -> source/images/)
  COLMAP over source/images                        -> <root>/<scan_id>/source/sparse/0/
  LangSplat preprocess.py on source/images         -> <root>/<scan_id>/source/language_features/
  3DGS train.py output folder                      -> <root>/<scan_id>/model/
  Run: relags benchmark --dataset 3dssg --root <root> --out OUT [--scenes scene01,...]   (docs/real_datasets.md)
# RIO10 subset: the authors' scene01..scene10 -> 3RScan scan ids.
scenes:
  scene01: c92fb592-f771-2064-8446-c2605c0202e9
  scene02: 50e7c0b1-0730-2a5f-8471-b240fa51b1d7
  scene03: 4acaebbe-6c10-2a2a-866a-f0e58185caf7
  scene04: c2d9933f-1947-2fbf-807f-c44bc1aed269
  scene05: 4238491e-60a7-271e-9fe8-eb04b4209883
  scene06: c92fb570-f771-2064-8700-e44ec1355c49
  scene07: 752cc597-920c-26f5-8c1b-a8a5c90a21d7
  scene08: 75c25989-9ca2-2844-97b4-31b81f7554b8
  scene09: 422885d9-192d-25fc-85de-b954f526b2ac
  scene10: 531cff10-0021-28f6-8f94-80db8fdbbbee
classes: 3dssg_classes160.txt      # datasets/vocab/
predicates: 3dssg_predicates.txt   # datasets/vocab/, 27, index 0 = none
object_ks: [5, 10]
predicate_ks: [3, 5]
triplet_percents: [1, 5]
none_distance: 0.5                 # Open3DSG: a `none` pair farther apart than this is a hit
paper: {object_recall: {5: 0.68, 10: 0.79}, predicate_recall: {3: 0.79, 5: 0.87}, triplet_recall: {1: 0.86, 5: 0.94}}
