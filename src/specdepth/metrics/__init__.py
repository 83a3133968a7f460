"""specdepth.metrics: the one definition of each metric (DESIGN.md "Metrics"), as ``skimage.metrics``.

A leaf: it imports numpy, SciPy and OpenCV and, of ours, only :mod:`specdepth.truth` (the
boundary and wrong-depth rules), so every stage scores the same way. One job per module:

- ``depth``: RMSE, MAE, REL and δ of a depth map against the truth;
- ``normals``: angle errors of normal maps, pooled or per image, and in constant memory;
- ``boundaries``: precision, recall and F of boundary maps at a pixel tolerance, ODS and OIS;
- ``removal``: how much of what a cleanup step removed was wrong depth;
- ``preservation``: how much of the raw depth that was right a correction kept;
- ``raw_depth``: a depth sensor's raw output against the truth (coverage, holes at edges, errors);
- ``material``: MSE and MAE of predicted material parameters;
- ``reliability``: where raw depth is missing or wrong, and P/R/F1/AUC of a map predicting it;
- ``common``: the region masks and the per-image average every module shares.
"""
