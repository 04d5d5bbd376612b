# LERF-OVS 2D open-vocabulary segmentation, LangSplat's layout and labels (ALGORITHMS.md §7).
# Adapter: relags/datasets/lerf.py. Metric: relags/eval/masks.py.
name: lerf
layout: |
  <root>/<scene>/                      e.g. <root>/figurines/
    images/                            RGB images (frame_00001.jpg, ...)
    sparse/0/                          COLMAP model (or model/cameras.json)
    language_features/                 LangSplat <image>_s.npy / _f.npy
    model/point_cloud/iteration_<n>/point_cloud.ply   trained Gaussians (also output/<scene>/...)
  <root>/label/<scene>/frame_<k>.json  labelme-style GT per evaluation frame:
                                       {"info": {"name", "width", "height"},
                                        "objects": [{"category", "bbox", "segmentation": [[x, y], ...]}]}
  <root>/label/<scene>/frame_<k>.jpg   the frame's image (optional)
  A frame is evaluated in the camera whose image name (without extension) equals the JSON stem.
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
