"""Perception: find the part in a scan, score the match, measure the error (thesis section 4.6).

The pipeline, one job per module:

    model.py       the part's CAD mesh sampled on its surface (normals from the mesh), its PPF
                   table trained and cached on disk (keyed by mesh content and settings)
    sampling.py    normal-aware subsampling (Vidal et al. 2018)
    scene.py       the scan cropped (optional region of interest), voxelized, normals estimated
    noise.py       the scan's depth noise (a sensor preset, or measured on the scan) and the inlier
                   tolerances and normal radius that follow it
    grid.py        points binned in cubic cells: the radius searches of the compiled loops
    ppf.py         point pair features and voting (Drost et al. 2010, Vidal et al. 2018; numba)
    poses.py       pose clustering
    refine.py      point-to-plane ICP (Open3D)
    score.py       the normalized score, like HALCON's: the share of the model on the scene
                   (noise-aware tolerances; less what the sensor saw through)
    visibility.py  which model points a viewpoint sees
    metrics.py     ADD, ADI, rotation and translation error, MSSD (BOP)
    nominal.py     the nominal search's limits, crop and vote mask (the inspection case)
    fixture.py     the scan registered on the fixture's CAD (the part's region cut out): the
                   sensor pose's correction, its information and covariance
    matcher.py     match_surface(), match_near(): all of the above behind one call and one Match result
    backends/      ours ("ppf"), OpenCV's cv2.ppf_match_3d ("opencv"), Open3D FPFH + RANSAC ("fpfh"),
                   each a `backends.base.Backend` (typing.Protocol) giving `Hypothesis`es
    config.py      MatcherConfig, the scenario's `matching` section

Patents: MVTec holds patents on Drost et al.'s point pair feature method (EP2385483, US8830229;
OpenCV's surface_matching module says so too). The "ppf" and "opencv" backends implement it; where
those patents apply, pick the "fpfh" backend (`matching: {backend: fpfh}`, `bestview match
--backend fpfh`), which uses FPFH features and RANSAC instead.
"""
