# LERF-OVS 2D open-vocabulary segmentation, LangSplat's layout and labels (ALGORITHMS.md §7).
# Adapter: relags/datasets/lerf.py. Metric: relags/eval/masks.py.
name: lerf
layout: |
  <root>/<scene>/                      e.g. <root>/figurines/
    images/                            RGB images (frame_00001.jpg, ...)
    sparse/0/                          COLMAP model (or model/cameras.json)
    language_features/                 LangSplat frame_00001_s.npy / _f.npy, at the original image
                                       size: resampled (nearest) to the cameras' size when they differ
    model/point_cloud/iteration_<n>/point_cloud.ply   trained Gaussians (also output/<scene>/...)
  <root>/label/<scene>/frame_<k>.json  LangSplat's GT per evaluation frame (not labelme):
                                       {"info": {"name": "frame_00002.jpg", "width", "height", ...},
                                        "objects": [{"category", "group", "segmentation": [[x, y], ...],
                                                     "area", "layer", "bbox": [x1, y1, x2, y2], ...}]};
                                       a category may occur several times in one frame (ORed)
  <root>/label/<scene>/frame_<k>.jpg   the frame's image (optional)
  A frame is evaluated in the camera whose image name (without extension) equals the JSON stem.
download: |
  LangSplat's lerf_ovs release: lerf_ovs/<scene>/ (images/, sparse/0/) -> <root>/<scene>/
                                lerf_ovs/label/<scene>/                -> <root>/label/<scene>/
  LangSplat preprocess.py on <scene>/images    -> <root>/<scene>/language_features/ (not language_features_dim3/)
  3DGS train.py output folder (-r 1 or -r 2)   -> <root>/<scene>/model/
  Run: relags benchmark --dataset lerf --root <root> --out OUT   (docs/real_datasets.md)
scenes: [figurines, ramen, teatime, waldo_kitchen]
threshold: 0.5                         # predicted mask = rendered query indicator > threshold
# With CLIP-like features, LERF's canonical-negative relevancy is the usual choice:
#   --set query.relevancy=lerf   (the run config decides; this file does not override it)
# Part-level queries. The paper categorised LERF queries manually and did not publish the list;
# this is OUR categorisation (a query is part-level when it names a piece of a larger labelled
# thing). Names absent from a scene's labels are ignored; every other query is object-level.
part_queries:
  figurines: [pirate hat, rubber duck with red hat]
  ramen: [egg, nori, kamaboko, onion segments, wavy noodles, pork belly]
  teatime: [bear nose, hooves, spoon handle, dall-e brand, tea in a glass]
  waldo_kitchen: [knife, spoon, plastic ladle]
paper: {figurines: 64.7, ramen: 51.2, teatime: 81.0, waldo_kitchen: 60.6, mean: 64.4, object: 65.3, part: 60.3}
