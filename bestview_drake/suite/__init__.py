"""The scene suite: parts, fixtures and the seeded generator of scenes/suite/.

- `parts`: the part library (each part's frame P documented; near-symmetric parts say which
  rotation almost maps them onto themselves and how much material tells them apart).
- `fixtures`: the fixture kinds (U-bracket, shelf, tote, clamp, bolted plate) and occluders, each a
  function of the part's size, its parameters and a random generator; convex pieces in A.
- `generate`: a scene = part + fixture + placement + occluders from a seed; writes the meshes,
  the scenario YAML and the truth YAML with fixed number formats (identical bytes every run).

``python -m bestview_drake.suite OUT_DIR`` regenerates scenes/suite/ from scenes/suite/suite.yaml.
"""
