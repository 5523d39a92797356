"""Render a :class:`gdbench.report.layouts.Table` as CSV, Markdown, LaTeX (booktabs), HTML or text.

A measured cell reads ``98.4 (500)``: the success rate in percent and the number of trials,
with ``--ci`` its 95% Wilson interval ``98.4 [97.1, 99.2] (500)``, and ``†`` when it has fewer
trials than the protocol asks for. Reported cells show the published rate. The best value of
each column is bold in Markdown, LaTeX and HTML. CSV keeps every number in its own column.
"""

from __future__ import annotations

import csv
import html
import io
from pathlib import Path

from gdbench.report.layouts import Cell, Table
from gdbench.report.tables import ReportError

FORMATS = ("csv", "md", "tex", "html")


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f}"


def cell_text(cell: Cell, ci: bool, dagger: str = "†", interval: tuple[str, str] = ("[", "]")) -> str:
    v = cell.value
    if v is None:
        return "-"
    if cell.reported is not None or cell.stats is None:
        return _pct(v)
    text = _pct(v)
    if ci and cell.mean is None:
        lo, hi = cell.stats.ci
        text += f" {interval[0]}{_pct(lo)}, {_pct(hi)}{interval[1]}"
    text += f" ({cell.stats.trials})"
    return text + (dagger if cell.short else "")


def _is_best(table: Table, col: int, cell: Cell) -> bool:
    if not table.bold_best:
        return False
    best = table.best(col)
    return best is not None and cell.value is not None and f"{cell.value:.4f}" == f"{best:.4f}" \
        and sum(1 for r in table.rows if r.cells[col].value is not None) > 1


# ----------------------------------------------------------------------------- CSV


def to_csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    header = [table.corner.lower(), "kind"]
    for c in table.columns:
        header += [f"{c}_rate", f"{c}_successes", f"{c}_trials", f"{c}_ci_low", f"{c}_ci_high", f"{c}_short"]
    w.writerow(header)
    for row in table.rows:
        out = [row.label.removesuffix(" (reported)") if row.reported else row.label,
               "reported" if row.reported else "measured"]
        for cell in row.cells:
            v = cell.value
            if cell.stats is not None and cell.reported is None:
                lo, hi = cell.stats.ci
                exact = cell.mean is None
                out += [_pct(v) if v is not None else "", str(cell.stats.successes), str(cell.stats.trials),
                        _pct(lo) if exact else "", _pct(hi) if exact else "", "1" if cell.short else "0"]
            else:
                out += [_pct(v) if v is not None else "", "", "", "", "", ""]
        w.writerow(out)
    return buf.getvalue()


# ----------------------------------------------------------------------------- Markdown and text


def _md_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def to_markdown(table: Table, ci: bool = False) -> str:
    lines = [f"**{_md_escape(table.title)}**", "",
             "| " + " | ".join(_md_escape(h) for h in [table.corner, *table.columns]) + " |",
             "| --- |" + " ---: |" * len(table.columns)]
    for row in table.rows:
        cells = []
        for i, c in enumerate(row.cells):
            t = _md_escape(cell_text(c, ci))
            cells.append(f"**{t}**" if _is_best(table, i, c) else t)
        label = f"*{_md_escape(row.label)}*" if row.reported else _md_escape(row.label)
        lines.append("| " + " | ".join([label, *cells]) + " |")
    if table.notes:
        lines += ["", *(f"- {_md_escape(n)}" for n in table.notes)]
    return "\n".join(lines) + "\n"


def to_text(table: Table, ci: bool = False) -> str:
    header = [table.corner, *table.columns]
    rows = [[r.label, *(cell_text(c, ci) for c in r.cells)] for r in table.rows]
    widths = [max(len(x[i]) for x in [header, *rows]) for i in range(len(header))]

    def fmt(cells: list[str]) -> str:
        return "  ".join([cells[0].ljust(widths[0]), *(c.rjust(w) for c, w in zip(cells[1:], widths[1:],
                                                                                     strict=True))]).rstrip()

    lines = [table.title, fmt(header), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
    return "\n".join(lines + [f"note: {n}" for n in table.notes]) + "\n"


# ----------------------------------------------------------------------------- LaTeX

_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
        "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def tex_escape(text: str) -> str:
    return "".join(_TEX.get(ch, ch) for ch in text)


def to_latex(table: Table, ci: bool = False) -> str:
    """A ``table`` environment with a booktabs ``tabular`` (needs ``\\usepackage{booktabs}``)."""
    ncol = len(table.columns)
    lines = [r"\begin{table}[t]", r"\centering", rf"\caption{{{tex_escape(table.title)}}}",
             rf"\label{{tab:{tex_escape(table.name).replace(chr(92) + '_', '-')}}}",
             r"\begin{tabular}{l" + "r" * ncol + "}", r"\toprule",
             " & ".join(tex_escape(h) for h in [table.corner, *table.columns]) + r" \\", r"\midrule"]
    shown_reported = False
    for row in table.rows:
        if row.reported and not shown_reported:
            shown_reported = True
            lines += [r"\midrule", rf"\multicolumn{{{ncol + 1}}}{{l}}{{\emph{{Reported}}}} \\"]
        cells = []
        for i, c in enumerate(row.cells):
            t = tex_escape(cell_text(c, ci, dagger="", interval=("[", "]")))
            if " (" in t:  # trials in small print
                rate, _, n = t.partition(" (")
                t = rf"{rate} {{\scriptsize ({n}}}"
            if c.short:
                t += r"$^\dagger$"
            cells.append(rf"\textbf{{{t}}}" if _is_best(table, i, c) else t)
        label = tex_escape(row.label.removesuffix(" (reported)") if row.reported else row.label)
        lines.append(" & ".join([label, *cells]) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if table.notes:
        notes = " ".join(tex_escape(n).replace("†", r"$^\dagger$") for n in table.notes)
        lines.append(rf"\par\smallskip{{\footnotesize {notes}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def latex_document(fragments: list[str]) -> str:
    """A standalone document holding table fragments (compiles with pdflatex as is)."""
    return "\n".join([r"\documentclass{article}", r"\usepackage[T1]{fontenc}", r"\usepackage{booktabs}",
                      r"\usepackage{amssymb}", r"\usepackage[margin=2cm,landscape]{geometry}",
                      r"\begin{document}", *fragments, r"\end{document}", ""])


# ----------------------------------------------------------------------------- HTML


def to_html(table: Table, ci: bool = False) -> str:
    e = html.escape
    out = [f"<table class=\"gdbench\">\n<caption>{e(table.title)}</caption>",
           "<thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in [table.corner, *table.columns]) + "</tr></thead>",
           "<tbody>"]
    for row in table.rows:
        tds = []
        for i, c in enumerate(row.cells):
            t = e(cell_text(c, ci))
            tds.append(f"<td><b>{t}</b></td>" if _is_best(table, i, c) else f"<td>{t}</td>")
        cls = " class=\"reported\"" if row.reported else ""
        out.append(f"<tr{cls}><th>{e(row.label)}</th>" + "".join(tds) + "</tr>")
    out.append("</tbody>\n</table>")
    if table.notes:
        out.append("<ul>" + "".join(f"<li>{e(n)}</li>" for n in table.notes) + "</ul>")
    return "\n".join(out) + "\n"


def html_document(fragments: list[str]) -> str:
    style = ("body{font-family:sans-serif} table.gdbench{border-collapse:collapse;margin:1em 0}"
             " td,th{padding:2px 8px;text-align:right} th:first-child{text-align:left}"
             " thead th{border-bottom:1px solid #000} tr.reported{font-style:italic;color:#555}")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>gdbench tables</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(fragments) + "</body></html>\n")


def write_layout_tables(tables: list[Table], out_dir: Path, formats: tuple[str, ...], ci: bool) -> list[Path]:
    """Write each table in each format (``<name>.<fmt>``), plus ``tables.tex`` / ``tables.html``
    documents holding all of them. Returns the paths written."""
    out = Path(out_dir)
    written: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for t in tables:
            for fmt in formats:
                text = {"csv": lambda t=t: to_csv(t), "md": lambda t=t: to_markdown(t, ci),
                        "tex": lambda t=t: to_latex(t, ci), "html": lambda t=t: to_html(t, ci)}[fmt]()
                p = out / f"{t.name}.{fmt}"
                p.write_text(text, encoding="utf-8")
                written.append(p)
        if tables and "tex" in formats:
            p = out / "tables.tex"
            p.write_text(latex_document([rf"\input{{{t.name}.tex}}" for t in tables]), encoding="utf-8")
            written.append(p)
        if tables and "html" in formats:
            p = out / "tables.html"
            p.write_text(html_document([to_html(t, ci) for t in tables]), encoding="utf-8")
            written.append(p)
    except OSError as exc:
        raise ReportError(f"cannot write tables to {out}: {exc.strerror or exc}") from exc
    return written
