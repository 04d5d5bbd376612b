# ScanNet v2 3D semantic segmentation (OpenGaussian / THGS / ReLaGS protocol; ALGORITHMS.md §7).
# Adapter: relags/datasets/scannet.py. Metric: relags/eval/semantic.py.
name: scannet
layout: |
  <root>/<scene>/                         e.g. <root>/scene0000_00/
    <scene>_vh_clean_2.labels.ply         GT: vertex property `label` = NYU40 id (0 = unannotated);
                                          older copies hold raw ScanNet category ids (values > 40):
                                          mapped through <root>/scannetv2-labels.combined.tsv (keyed
                                          on raw_category; its id column is not unique), else refused
    model/point_cloud/iteration_<n>/point_cloud.ply   trained Gaussians (highest n is used;
                                          also point_cloud/iteration_<n>/..., model/point_cloud.ply)
    model/cameras.json | source/sparse/0 | transforms.json    cameras
    source/images/                        RGB images (optional)
    source/language_features/             LangSplat <image>_s.npy / _f.npy
  Gaussians initialised from the labelled vertices map 1:1 when their counts are equal; otherwise
  (pruning, densification) each Gaussian takes its nearest vertex's label (L2).
download: |
  ScanNet v2 (download-scannet.py) scans/<scene>/<scene>_vh_clean_2.labels.ply -> <root>/<scene>/
  scannetv2-labels.combined.tsv (top of the download)  -> <root>/ (a copy: links out of <root> are refused)
  frames used to train the Gaussians + their poses      -> <root>/<scene>/source/images/, source/sparse/0/
  LangSplat preprocess.py on those frames               -> <root>/<scene>/source/language_features/
  3DGS train.py output folder                           -> <root>/<scene>/model/
  Run: relags benchmark --dataset scannet --root <root> --out OUT   (docs/real_datasets.md)
scenes: [scene0000_00, scene0062_00, scene0070_00, scene0097_00, scene0140_00,
         scene0200_00, scene0347_00, scene0400_00, scene0590_00, scene0645_00]
vocabulary: scannet_nyu40.tsv      # in datasets/vocab/ (relags.datasets.vocab.nyu40)
subsets: [in19, in15, in10]        # columns of the TSV; task names scannet_19 / scannet_15 / scannet_10
min_opacity: 0.1                   # Gaussians with activated opacity below this are ignored
level: 3                           # hierarchy level whose cluster features label the Gaussians (L = objects)
paper:                             # mIoU / mAcc in percent
  in19: [32.35, 44.52]
  in15: [40.04, 60.59]
  in10: [47.17, 66.08]
