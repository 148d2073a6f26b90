"""The whole system, as the course and the command line use it (application wiring, not maths).

    pipeline.py       MotionRAGDiff: fit / save / load / generate (stage 1 + stage 2)
    zoo.py            the course models: shipped in models/ (make course-models), or cached
    evaluation.py     the held-out evaluation table (Ground Truth, random walk, stage 1, stage 2)
    demo.py           ``demo()``: the main job, returning a ``DemoResult``
    manifest.py       model folders: versions, profile, data fingerprint, checksums
    notebook.py       ``setup_notebook()``: the one call at the top of every notebook
    exercises.py      the checkers of the notebooks' exercises (``attempt(check, fn)``)

Imports here are lazy: ``import mrdlib.course`` loads no torch.
"""
