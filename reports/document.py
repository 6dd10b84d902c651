"""A tiny document model rendered twice: ``report.md`` (figures linked from ``figures/``) and a
self-contained ``report.html`` (PNG figures and GIFs inline as base64, tables as HTML).

No Markdown library is needed: the blocks are built by :mod:`reports.__main__` and each block
knows both renderings. Inline markup in text is limited to ``code``, **bold**, _emphasis_ and [links](url).
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

from reports.figures import Figure
from reports.tables import WrittenTable


@dataclass
class Doc:
    title: str
    blocks: list[tuple] = field(default_factory=list)

    def heading(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def para(self, text: str) -> None:
        self.blocks.append(("p", text))

    def bullets(self, items: list[str]) -> None:
        if items:
            self.blocks.append(("ul", list(items)))

    def table(self, table: WrittenTable, note: str = "") -> None:
        self.blocks.append(("table", table, note))

    def figure(self, fig: Figure) -> None:
        self.blocks.append(("fig", fig))

    def gif(self, path: Path, caption: str) -> None:
        self.blocks.append(("gif", Path(path), caption))

    # ------------------------------------------------------------------ markdown

    def to_markdown(self, out_dir: Path) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                out += ["#" * (b[1] + 1) + " " + b[2], ""]
            elif kind == "p":
                out += [b[1], ""]
            elif kind == "ul":
                out += [f"- {item}" for item in b[1]] + [""]
            elif kind == "table":
                t: WrittenTable = b[1]
                out += [t.markdown.rstrip("\n"), ""]
                links = f"[csv]({_rel(t.csv, out_dir)}) · [tex]({_rel(t.tex, out_dir)})"
                out += [f"{b[2]} ({links})" if b[2] else f"({links})", ""]
            elif kind == "fig":
                f: Figure = b[1]
                out += [f"![{f.name}]({_rel(f.png, out_dir)})", "",
                        f"*{f.caption}* ([svg]({_rel(f.svg, out_dir)}))", ""]  # fmt: skip
            elif kind == "gif":
                out += [f"![{b[2]}]({_rel(b[1], out_dir)})", "", f"*{b[2]}*", ""]
        return "\n".join(out).rstrip() + "\n"

    # ------------------------------------------------------------------ html

    def to_html(self, out_dir: Path) -> str:
        body = [f"<h1>{html.escape(self.title)}</h1>"]
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                level = min(b[1] + 1, 6)
                body.append(f"<h{level}>{_inline(b[2])}</h{level}>")
            elif kind == "p":
                body.append(f"<p>{_inline(b[1])}</p>")
            elif kind == "ul":
                body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b[1]) + "</ul>")
            elif kind == "table":
                t: WrittenTable = b[1]
                head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
                rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in t.rows)
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
                links = (f'<a href="{html.escape(_rel(t.csv, out_dir))}">csv</a> · '
                         f'<a href="{html.escape(_rel(t.tex, out_dir))}">tex</a>')  # fmt: skip
                note = (_inline(b[2]) + " ") if b[2] else ""
                body.append(f'<p class="note">{note}({links})</p>')
            elif kind == "fig":
                f: Figure = b[1]
                data = base64.b64encode(f.png.read_bytes()).decode()
                body.append(f'<figure><img alt="{html.escape(f.name)}" src="data:image/png;base64,{data}">'
                            f"<figcaption>{_inline(f.caption)}</figcaption></figure>")  # fmt: skip
            elif kind == "gif":
                data = base64.b64encode(b[1].read_bytes()).decode()
                body.append(f'<figure><img alt="{html.escape(b[2])}" src="data:image/gif;base64,{data}">'
                            f"<figcaption>{_inline(b[2])}</figcaption></figure>")  # fmt: skip
        return _HTML.format(title=html.escape(self.title), body="\n".join(body))


def _rel(path: Path, out_dir: Path) -> str:
    try:
        return Path(path).resolve().relative_to(Path(out_dir).resolve()).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _inline(text: str) -> str:
    s = html.escape(text)
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    s = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", s)
    s = re.sub(r"(?<!\w)_([^_]+)_(?!\w)", r"<em>\1</em>", s)
    s = re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r'<a href="\2">\1</a>', s)
    return s


_HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0; font-size: 0.85em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; }}
th {{ background: #f2f2f2; }}
tbody tr:nth-child(even) {{ background: #fafafa; }}
figure {{ margin: 1em 0; }} figure img {{ max-width: 100%; }}
figcaption {{ font-size: 0.85em; color: #555; }}
p.note {{ font-size: 0.8em; color: #666; }}
code {{ background: #f4f4f4; padding: 0 0.2em; }}
</style></head><body>
{body}
</body></html>
"""
