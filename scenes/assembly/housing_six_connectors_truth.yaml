# The real housing_six_connectors, every part where it should be (the correct mounting).
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
parts: []
seed: 1
