"""The site's environment page (docs/gen_envs.py) renders every declaration and its tables."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from vsenvs.catalog import DECLARATIONS, resolve

GENERATOR = Path(__file__).resolve().parent.parent / "docs" / "gen_envs.py"


@pytest.fixture(scope="module")
def gen_envs():
    spec = importlib.util.spec_from_file_location("gen_envs", GENERATOR)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # imported, it writes nothing
    return module


def test_section_joins_wrapped_rows_and_repeats_the_header_after_a_paragraph(gen_envs):
    doc = """Intro.

    ## Arguments

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``a`` | ``1`` | first, wrapped
    over two lines |

    A paragraph about ``a`` (:class:`~pkg.mod.Thing`).
    | ``b`` | ``2`` | second |

    ## Version History

    * v1: initial version.
    """
    text = gen_envs.section(doc, "Arguments")
    assert "| ``a`` | ``1`` | first, wrapped over two lines |" in text
    assert "`Thing`" in text and ":class:" not in text
    header = "| kwarg | default | meaning |\n| --- | --- | --- |"
    assert text.count(header) == 2  # the rows after the paragraph are a table again
    assert text.endswith(header + "\n| ``b`` | ``2`` | second |")
    assert gen_envs.section(doc, "Version History") == "* v1: initial version."
    assert gen_envs.section(doc, "Rewards") == ""


def test_the_page_has_every_declared_id_with_its_documented_kwargs(gen_envs):
    page = gen_envs.page()
    for d in DECLARATIONS.values():
        assert f"## `{d.id}`" in page
        part = page.split(f"## `{d.id}`")[1].split("\n## ")[0]
        for title in ("### Spaces", "### Context features", "### Arguments", "### Version History"):
            assert title in part, (d.id, title)
        doc = resolve(d.entry_point).__doc__
        if "## Arguments" not in doc:  # a goal variant: its task's table
            doc = resolve(DECLARATIONS[d.task_of].entry_point).__doc__
        for kwarg in re.findall(r"^\s*\| ``(\w+)``", doc.split("## Arguments")[1], re.M):
            assert f"| ``{kwarg}``" in part, (d.id, kwarg)
        # every table row is one line: no row the Markdown renderer would cut
        rows = [line for line in part.splitlines() if line.startswith("|")]
        assert all(line.endswith("|") for line in rows), d.id
