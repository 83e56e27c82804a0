"""Tables as data, rendered to Markdown and LaTeX (booktabs)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MISSING = "—"

_LATEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                  "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                  "^": r"\textasciicircum{}"}
_LATEX_SYMBOLS = {"±": r"$\pm$", "—": "---", "×": r"$\times$", "·": r"$\cdot$", "≥": r"$\geq$"}


@dataclass
class Table:
    """A titled table of strings; ``records`` keeps the raw values behind each row."""

    name: str
    title: str
    columns: list[str]
    rows: list[list[str]]
    notes: list[str] = field(default_factory=list)
    records: list[dict[str, Any]] = field(default_factory=list)

    def column(self, name: str) -> list[str]:
        """The cells of column ``name``, top to bottom."""
        if name not in self.columns:
            raise ValueError(f"table {self.name} has no column {name!r}; it has {self.columns}")
        k = self.columns.index(name)
        return [row[k] for row in self.rows]

    def to_markdown(self) -> str:
        def line(cells: list[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        out = [f"### {self.title}", "", line(self.columns),
               "|" + "|".join("---" for _ in self.columns) + "|"]
        out += [line(row) for row in self.rows] or [line([MISSING] * len(self.columns))]
        if self.notes:
            out += [""] + [f"- {note}" for note in self.notes]
        return "\n".join(out) + "\n"

    def to_latex(self) -> str:
        spec = "l" * min(2, len(self.columns)) + "c" * max(0, len(self.columns) - 2)
        out = [r"\begin{table}[t]", r"\centering", rf"\begin{{tabular}}{{{spec}}}",
               r"\toprule",
               " & ".join(rf"\textbf{{{latex_escape(c)}}}" for c in self.columns) + r" \\",
               r"\midrule"]
        out += [" & ".join(latex_escape(c) for c in row) + r" \\" for row in self.rows]
        out += [r"\bottomrule", r"\end{tabular}"]
        caption = latex_escape(self.title)
        if self.notes:
            caption += " " + " ".join(latex_escape(n) for n in self.notes)
        out += [rf"\caption{{{caption}}}", rf"\label{{tab:{self.name}}}", r"\end{table}"]
        return "\n".join(out) + "\n"

    def write(self, out_dir: Path) -> list[Path]:
        """``<name>.md`` and ``<name>.tex`` in ``out_dir``."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        md, tex = out_dir / f"{self.name}.md", out_dir / f"{self.name}.tex"
        md.write_text(self.to_markdown())
        tex.write_text(self.to_latex())
        return [md, tex]


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped and a few symbols in math mode."""
    out = "".join(_LATEX_ESCAPES.get(ch, ch) for ch in text)
    for sym, tex in _LATEX_SYMBOLS.items():
        out = out.replace(sym, tex)
    return out


def format_estimate(est: Any, digits: int = 3) -> str:
    """``mean ± half`` for a symmetric (t) interval, ``mean [low, high]`` for Wilson,
    the bare mean without an interval, :data:`MISSING` for ``None``."""
    if est is None:
        return MISSING
    if est.low is None:
        return f"{est.mean:.{digits}f}"
    if est.kind == "wilson":
        return f"{est.mean:.{digits}f} [{est.low:.{digits}f}, {est.high:.{digits}f}]"
    return f"{est.mean:.{digits}f} ± {est.half_width:.{digits}f}"
