#!/usr/bin/env python3
"""Regenerate katex-header.html: KaTeX inlined, so the docs' math renders offline.

rustdoc copies the file given to `--html-in-header` (.cargo/config.toml, and
[package.metadata.docs.rs] for docs.rs) into the <head> of every page, and pages sit at
different depths, so nothing in it can refer to a file of its own by a relative path. This
script therefore inlines everything from the npm package `katex`:

- dist/katex.min.css in a <style>, with the woff2 fonts of FONTS as data URIs; the other
  @font-face rules are dropped, and text in those faces (Fraktur, Script, Typewriter, ...:
  none of estim's docs use them) falls back to the browser's fonts;
- dist/katex.min.js and dist/contrib/auto-render.min.js in <script>s;
- the call of renderMathInElement with estim's delimiters ($...$, $$...$$, \\(...\\),
  \\[...\\]), after the page is parsed.

KaTeX's MIT license is copied into the header's leading comment and into LICENSE-KaTeX.

Usage: scripts/vendor_katex.py [--version 0.16.47 | --tarball katex-0.16.47.tgz]

Without --tarball it runs `npm pack katex@VERSION` in a temporary directory (npm's
registry, checked against the integrity npm reports). The output depends only on the
tarball, so the same version gives the same file.
"""
import argparse
import base64
import hashlib
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import textwrap

VERSION = "0.16.47"

# The faces estim's doc math uses, found by rendering each of its formulas with KaTeX's
# renderToString (node) and collecting the font classes of the output: variables
# (Math-Italic), upright text and operators (Main-Regular), \mathsf{T} (SansSerif),
# \mathcal (Caligraphic), \mathbb and \gtrsim (AMS), and large operators and delimiters
# (\sum, \sqrt, \Bigl, matrix brackets: Size1-4). No bold or text-italic face is used;
# KaTeX would synthesize them from Main-Regular.
FONTS = [
    "KaTeX_Main-Regular",
    "KaTeX_Math-Italic",
    "KaTeX_AMS-Regular",
    "KaTeX_Caligraphic-Regular",
    "KaTeX_SansSerif-Regular",
    "KaTeX_Size1-Regular",
    "KaTeX_Size2-Regular",
    "KaTeX_Size3-Regular",
    "KaTeX_Size4-Regular",
]

DELIMITERS = """\
document.addEventListener("DOMContentLoaded", function () {
    renderMathInElement(document.body, {
        delimiters: [
            {left: "$$", right: "$$", display: true},
            {left: "\\\\(", right: "\\\\)", display: false},
            {left: "$", right: "$", display: false},
            {left: "\\\\[", right: "\\\\]", display: true}
        ]
    });
});"""

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def npm_pack(version, directory):
    out = subprocess.run(
        ["npm", "pack", f"katex@{version}", "--json", "--pack-destination", directory],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    name = re.search(r'"filename":\s*"([^"]+)"', out).group(1)
    return os.path.join(directory, name)


def inline_fonts(css, files, fonts):
    """Rewrite each @font-face of css: the woff2 of a face in fonts as a data URI, the
    others dropped."""
    kept = []

    def face(m):
        rule = m.group(0)
        url = re.search(r"url\(fonts/([A-Za-z0-9_-]+)\.woff2\)", rule)
        if not url:
            sys.exit(f"unexpected @font-face rule: {rule[:120]}")
        name = url.group(1)
        if name not in fonts:
            return ""
        data = base64.b64encode(files[f"package/dist/fonts/{name}.woff2"]).decode("ascii")
        kept.append(name)
        return re.sub(
            r"src:[^;}]*",
            f'src:url(data:font/woff2;base64,{data}) format("woff2")',
            rule,
        )

    css = re.sub(r"@font-face\{[^}]*\}", face, css)
    missing = sorted(set(fonts) - set(kept))
    if missing:
        sys.exit(f"fonts not in the package: {missing}")
    if "url(fonts/" in css:
        sys.exit("a font URL is left in the CSS")
    return css


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--version", default=VERSION)
    parser.add_argument("--tarball", help="a katex-X.Y.Z.tgz already downloaded")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        tarball = args.tarball or npm_pack(args.version, tmp)
        with open(tarball, "rb") as f:
            raw = f.read()
        with tarfile.open(tarball) as tar:
            files = {
                m.name: tar.extractfile(m).read() for m in tar.getmembers() if m.isfile()
            }
    integrity = "sha512-" + base64.b64encode(hashlib.sha512(raw).digest()).decode("ascii")
    version = re.search(r'"version":\s*"([^"]+)"', files["package/package.json"].decode()).group(1)
    license_text = files["package/LICENSE"].decode("utf-8").strip()
    css = inline_fonts(files["package/dist/katex.min.css"].decode("utf-8"), files, FONTS)
    js = files["package/dist/katex.min.js"].decode("utf-8").strip()
    auto = files["package/dist/contrib/auto-render.min.js"].decode("utf-8").strip()
    for name, text in [("katex.min.js", js), ("auto-render.min.js", auto), ("css", css)]:
        if re.search(r"</(script|style)|<!--", text, re.I):
            sys.exit(f"{name} cannot be inlined: it holds a closing tag or <!--")

    about = textwrap.fill(
        f"KaTeX {version} (npm package katex, {integrity}), inlined so that the math in "
        "estim's docs renders offline: dist/katex.min.css with the woff2 fonts "
        + ", ".join(f.removeprefix("KaTeX_") for f in FONTS)
        + " as data URIs (the other faces are dropped and fall back to the browser's "
        "fonts), dist/katex.min.js and dist/contrib/auto-render.min.js. Generated by "
        "scripts/vendor_katex.py: do not edit by hand.",
        width=90,
        break_on_hyphens=False,
        break_long_words=False,
    )
    comment = f"""<!--
{about}

{license_text}
-->"""
    header = "\n".join(
        [
            comment,
            f"<style>{css}</style>",
            f"<script>{js}</script>",
            f"<script>{auto}</script>",
            f"<script>\n{DELIMITERS}\n</script>",
            "",
        ]
    )
    with open(os.path.join(ROOT, "katex-header.html"), "w", encoding="utf-8") as f:
        f.write(header)
    with open(os.path.join(ROOT, "LICENSE-KaTeX"), "w", encoding="utf-8") as f:
        f.write(
            f"katex-header.html inlines KaTeX {version} (https://katex.org, npm package katex),\n"
            "generated by scripts/vendor_katex.py. KaTeX's license:\n\n"
            f"{license_text}\n"
        )
    print(f"katex-header.html: KaTeX {version}, {len(header.encode('utf-8'))} bytes")


if __name__ == "__main__":
    main()
