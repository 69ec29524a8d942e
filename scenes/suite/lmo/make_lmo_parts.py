"""Decimated copies of two LM-O models for the scene suite (issue 23: parts that are scanned meshes
of real objects): metres, bottom face at z = 0, centred in x and y.

    .venv/bin/python scenes/suite/lmo/make_lmo_parts.py ../shared/realdata/lmo
"""
import sys
import numpy as np, trimesh, fast_simplification
src = f"{sys.argv[1]}/models"
for obj, name in [(6, "cat"), (9, "duck")]:
    mesh = trimesh.load(f"{src}/obj_{obj:06d}.ply", force="mesh", process=True)
    v, f = fast_simplification.simplify(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64),
                                        target_count=4000)
    m = trimesh.Trimesh(v / 1000.0, f, process=True)
    lo, hi = m.bounds
    m.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    path = f"scenes/suite/lmo/lmo_{name}.obj"
    header = (f"# LM-O (BOP) model obj_{obj:06d} ({name}), a scanned mesh of a real object (Hinterstoisser et al. 2012;\n"
              f"# BOP, Hodan et al.), decimated to {len(m.faces)} faces, metres, bottom at z = 0, centred in x and y.\n")
    text = trimesh.exchange.obj.export_obj(m, include_normals=False, include_texture=False, digits=6)
    open(path, "w").write(header + text)
    print(path, len(m.faces), m.is_watertight, m.extents)
