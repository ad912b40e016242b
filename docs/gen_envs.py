"""Write the site's ``environments.md`` from :data:`vsenvs.catalog.DECLARATIONS` (never typed).

Run by mkdocs-gen-files at ``mkdocs build`` (mkdocs.yml), or directly to print the page:
``python docs/gen_envs.py``. Per declared ID: the declaration (paper, kind, entry point, time
limit, classical policies), the spaces of ``gym.make(id).unwrapped``, its context features
(``env.unwrapped.context_space``) and the ``## Arguments`` and ``## Version History`` sections
of the entry point's class docstring.
"""

from __future__ import annotations

import inspect
import re
import sys
from collections.abc import Iterator

import gymnasium as gym
import numpy as np

import vsenvs  # noqa: F401  (registers the IDs)
from vsenvs.catalog import DECLARATIONS, Declaration, resolve

PAGE = "environments.md"
# A Sphinx role, ``:class:`~a.b.C``` or ``:func:`a.b.f```: shown as the code span of its target
# (only the last name after a ``~``).
ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc):`(~?)([\w.]+)`")


def _role(match: re.Match[str]) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def section(doc: str, title: str) -> str:
    """The ``## title`` section of a Gymnasium-style docstring as Markdown ('' if absent).

    The docstring's continuation lines of a table row are joined to the row (Markdown tables
    are one line a row); rows that resume a table after a paragraph get its header again; roles
    become code spans.
    """
    parts = re.split(r"^## ", inspect.cleandoc(doc), flags=re.MULTILINE)
    body = next((p.split("\n", 1)[1] for p in parts if p.startswith(title + "\n")), "")
    lines: list[str] = []
    header: list[str] = []
    for line in body.strip().splitlines():
        stripped = line.strip()
        in_row = bool(lines) and lines[-1].startswith("|")
        if in_row and not lines[-1].endswith("|") and stripped:
            lines[-1] += " " + stripped
        elif stripped.startswith("|"):
            if not in_row and header:
                lines.extend(["", *header])
            lines.append(stripped)
            if len(lines) >= 2 and set(stripped) <= set("|- ") and not header:
                header = lines[-2:]
        else:
            if in_row and stripped:
                lines.append("")  # a paragraph right after a table
            lines.append(line)
    return ROLE.sub(_role, "\n".join(lines))


def _anchor(env_id: str) -> str:
    """The heading ``## `env_id``` 's anchor (the toc extension's slug)."""
    return re.sub(r"[^\w-]", "", env_id.lower())


def _space(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Dict):
        keys = "\n".join(f"    * `{k}`: `{_space_repr(v)}`" for k, v in space.spaces.items())
        return "`Dict`, keys:\n\n" + keys
    return f"`{_space_repr(space)}`"


def _bound(values: np.ndarray) -> str:
    """A Box bound: its value if uniform, its components if a few, else their range."""
    low, high = values.min(), values.max()
    if low == high:
        return f"{low:g}"
    if values.size <= 8:
        return "[" + ", ".join(f"{v:.4g}" for v in values.ravel()) + "]"
    return f"[{low:g} .. {high:g}]"


def _space_repr(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Box):
        bounds = f"{_bound(space.low)}, {_bound(space.high)}"
        return f"Box({bounds}, {space.shape}, {space.dtype})"
    return repr(space)


def _context_table(env: gym.Env) -> str:
    space = env.unwrapped.context_space
    rows = [
        "| feature | unit | default | range | source |",
        "| --- | --- | --- | --- | --- |",
    ]
    for f in space.features:
        rows.append(
            f"| `{f.name}` | {f.unit} | {f.default:g} | [{f.low:g}, {f.high:g}] | {f.source} |"
        )
    return "\n".join(rows)


def environment(d: Declaration) -> Iterator[str]:
    """The page's section for ``d``."""
    cls = resolve(d.entry_point)
    env = gym.make(d.id)
    try:
        policies = ", ".join(f"`{name}`" for name in d.policies) or "none (SB3 + HER agents)"
        yield f"## `{d.id}`\n"
        yield f"{d.summary}.\n"
        yield "| | |\n| --- | --- |"
        yield f"| paper | {f'[{d.paper}](paper{d.paper}.md)' if d.paper else '—'} |"
        yield f"| kind | {d.kind} |"
        yield f"| entry point | `{d.entry_point}` |"
        yield f"| registration kwargs | `{dict(d.kwargs)}` |" if d.kwargs else ""
        yield f"| max_episode_steps | {d.max_episode_steps} |"
        yield f"| classical policies | {policies} |"
        yield f"| agents' kwargs | `{dict(d.train_kwargs)}` |\n"
        yield "### Spaces\n"
        yield f"* action space: {_space(env.action_space)}"
        yield f"* observation space: {_space(env.observation_space)}\n"
        yield "### Context features\n"
        yield "The features `context=` sets ([contexts](contexts.md)):\n"
        yield _context_table(env) + "\n"
        for title in ("Arguments", "Version History"):
            yield f"### {title}\n"
            text = section(cls.__doc__ or "", title)
            if not text and d.task_of:  # a goal variant documents them as its task's
                task = DECLARATIONS[d.task_of]
                yield f"As [`{task.id}`](#{_anchor(task.id)})'s:\n"
                text = section(resolve(task.entry_point).__doc__ or "", title)
            yield text + "\n"
    finally:
        env.close()


def page() -> str:
    """The whole page."""
    lines = [
        "# Environments\n",
        "Generated at build time from `vsenvs.catalog.DECLARATIONS`, the environments' spaces "
        "and their class docstrings (`docs/gen_envs.py`).\n",
    ]
    for d in DECLARATIONS.values():
        lines.extend(line for line in environment(d) if line)
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(page())
elif __name__ == "<run_path>":  # mkdocs-gen-files runs the script with runpy.run_path
    import mkdocs_gen_files

    with mkdocs_gen_files.open(PAGE, "w") as out:
        out.write(page())
