"""The package's shape: the paper's sections hold maths only, wiring sits at the edges, imports
flow one way (no circles), and the command table hides no broken command."""
import ast
import os
import subprocess
import sys

import networkx as nx
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = os.path.join(ROOT, "mrdlib")
#: The paper's sections (Sec. 3.1, 3.2, 3.3, 4): maths, no application wiring.
SECTIONS = ("contrastive", "graph", "diffusion", "metrics")
#: Application wiring and the edges of the library.
WIRING = ("course", "cli", "render")
#: Old flat module names kept as one-line aliases for users (``sys.modules`` redirects).
ALIASES = {"pipeline", "zoo", "stage1", "smoothing", "widgets", "manifest"}


def module_name(path: str) -> str:
    rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
    return rel[:-len(".__init__")] if rel.endswith(".__init__") else rel


def imports_of(path: str) -> set:
    """mrdlib modules imported anywhere in the file (module level or inside functions)."""
    name = module_name(path)
    package = name if path.endswith("__init__.py") else name.rsplit(".", 1)[0]
    tree = ast.parse(open(path).read(), path)
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mrdlib"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "mrdlib":
                continue
            for a in node.names:                  # ``from . import x`` may name a module
                sub = f"{mod}.{a.name}"
                found.add(sub if os.path.exists(_path(sub)) or os.path.isdir(_dir(sub)) else mod)
    found.discard(name)
    return found


def _path(mod: str) -> str:
    return os.path.join(ROOT, *mod.split(".")) + ".py"


def _dir(mod: str) -> str:
    return os.path.join(ROOT, *mod.split("."))


def import_graph() -> nx.DiGraph:
    g = nx.DiGraph()
    for folder, _, files in os.walk(PKG):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(folder, f)
                src = module_name(path)
                if src.split(".")[-1] in ALIASES and src.count(".") == 1:
                    continue                      # the one-line aliases point at the new homes
                g.add_node(src)
                for dst in imports_of(path):
                    g.add_edge(src, dst)
    return g


def test_no_import_circles():
    cycles = [c for c in nx.strongly_connected_components(import_graph()) if len(c) > 1]
    assert cycles == [], f"import circles: {cycles}"


def test_the_import_graph_is_read_correctly():
    g = import_graph()       # guards the test above: a parser that found nothing would pass it
    assert g.has_edge("mrdlib.course.pipeline", "mrdlib.graph.stage1")
    assert g.has_edge("mrdlib.graph.stage1", "mrdlib.windows")
    assert g.has_edge("mrdlib.cli", "mrdlib.errors")
    bad = nx.DiGraph([("a", "b"), ("b", "a")])
    assert [c for c in nx.strongly_connected_components(bad) if len(c) > 1]


@pytest.mark.parametrize("section", SECTIONS)
def test_the_papers_sections_do_not_import_the_wiring(section):
    g = import_graph()
    part = lambda mod: (mod.split(".") + [""])[1]
    offending = sorted((a, b) for a, b in g.edges if part(a) == section and part(b) in WIRING)
    assert offending == []


def test_no_loose_rendering_or_cli_modules_at_the_top():
    top = sorted(f for f in os.listdir(PKG) if f.endswith(".py"))
    assert not [f for f in top if f.startswith("render") or f.endswith("_cli.py")]
    assert "evaluation_set.py" not in top and "notebook.py" not in top


def test_every_command_module_imports_and_registers():
    from mrdlib import cli
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"info", "demo", "generate", "render", "evaluate", "train"} <= set(sub.choices)
    train = sub.choices["train"]
    tsub = next(a for a in train._actions if a.dest == "model")
    assert set(tsub.choices) == {"contrastive", "diffusion"}
    for module, _, _ in cli.COMMANDS:
        assert os.path.exists(os.path.join(PKG, "cli", module + ".py"))


def test_a_broken_command_module_is_an_error_not_a_missing_command(tmp_path):
    # A command whose module cannot import must fail loudly, not silently disappear.
    code = ("import sys, mrdlib.cli as c\n"
            "c.COMMANDS = c.COMMANDS + (('no_such_module', 'add', None),)\n"
            "c.build_parser()\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode != 0 and "no_such_module" in r.stderr


def test_old_import_paths_still_work():
    import mrdlib.course.pipeline as new_pipeline
    import mrdlib.graph.stage1 as new_stage1
    import mrdlib.pipeline as old_pipeline
    import mrdlib.stage1 as old_stage1
    from mrdlib import widgets, zoo
    from mrdlib.course import zoo as new_zoo
    from mrdlib.render import widgets as new_widgets
    assert old_pipeline is new_pipeline and old_stage1 is new_stage1
    assert zoo is new_zoo and widgets is new_widgets


def test_every_model_folder_reads_through_one_helper(tmp_path):
    """Contrastive and diffusion models share one folder format and its one set of errors."""
    import json

    import torch

    from mrdlib.errors import ModelError
    from mrdlib.model_folder import read_model_folder, save_model_folder
    save_model_folder(tmp_path / "m", {"w": torch.ones(2)}, {"config": {"a": 1}})
    tensors, config = read_model_folder(tmp_path / "m")
    assert config == {"config": {"a": 1}} and torch.equal(tensors["w"], torch.ones(2))
    (tmp_path / "m" / "config.json").write_text(json.dumps([1, 2]))
    with pytest.raises(ModelError, match="expected a JSON object, found list"):
        read_model_folder(tmp_path / "m")
    (tmp_path / "m" / "config.json").write_text("{not json")
    with pytest.raises(ModelError, match="as JSON, found unreadable"):
        read_model_folder(tmp_path / "m", "contrastive model")
    from mrdlib.contrastive import ContrastiveModel
    from mrdlib.diffusion.train import load_model
    for loader, what in ((ContrastiveModel.load, "contrastive model"),
                         (load_model, "diffusion checkpoint")):
        with pytest.raises(ModelError, match=f"expected a saved {what} file, found nothing"):
            loader(tmp_path / "empty")
    save_model_folder(tmp_path / "d", {"w": torch.ones(2)}, {"diffusion": {"window": "x"}})
    with pytest.raises(ModelError, match=r"d/config\.json: expected a 'normalizer' object"):
        load_model(tmp_path / "d")
