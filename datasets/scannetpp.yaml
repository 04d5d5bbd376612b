# ScanNet++ relation-guided 3D segmentation, RelationField's benchmark (ALGORITHMS.md §7).
# Adapter: relags/datasets/scannetpp.py. Metric: relags/eval/relation_seg.py.
name: scannetpp
layout: |
  <root>/<scene>/                       e.g. <root>/25f3b7a318/
    scans/mesh_aligned_0.05.ply         ScanNet++ mesh; its vertices carry the query labels
    model/point_cloud/iteration_<n>/point_cloud.ply   trained Gaussians
    model/cameras.json | source/sparse/0 | transforms.json
    source/language_features/
  <root>/relation_queries.csv           one row per query: query_id,scene,subject,predicate,object
                                        (optional column label_file, relative to <root>)
  <root>/relation_labels/<scene>/<query_id>.txt   one int per mesh vertex (0 other, 1 subject,
                                        2 object); .npy (int array) also accepted
  The RelationField release's own file names may differ: convert them to this layout (one CSV,
  one label file per query); the adapter checks every file it names.
download: |
  ScanNet++ data/<scene>/scans/mesh_aligned_0.05.ply  -> <root>/<scene>/scans/
  RelationField's relation queries and labels          -> <root>/relation_queries.csv and
                                                          <root>/relation_labels/<scene>/<query_id>.txt (converted)
  images + cameras the Gaussians were trained on       -> <root>/<scene>/source/images/, source/sparse/0/
  LangSplat preprocess.py, 3DGS train.py output        -> <root>/<scene>/source/language_features/, model/
  Run: relags benchmark --dataset scannetpp --root <root> --out OUT   (docs/real_datasets.md)
scenes: [25f3b7a318, 40aec5fffa, 45b0dac5e3, 5eb31827b7, 6115eddb86, 7831862f02, 7b6477cb95, a24f64f7fb]
n_queries: 26
subject_label: 1
object_label: 2
paper: {miou: 0.56}
