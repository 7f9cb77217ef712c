"""A built-in 5x7 bitmap font and a text stamper, so labels need no font files."""

from __future__ import annotations

import numpy as np

GLYPH_W, GLYPH_H = 5, 7

# Each glyph is 7 rows of 5 characters, '#' = ink.  Lower case is drawn as upper
# case; characters without a glyph draw as '?'.
_GLYPHS = {
    " ": ".....|.....|.....|.....|.....|.....|.....",
    "A": ".###.|#...#|#...#|#####|#...#|#...#|#...#",
    "B": "####.|#...#|#...#|####.|#...#|#...#|####.",
    "C": ".###.|#...#|#....|#....|#....|#...#|.###.",
    "D": "###..|#..#.|#...#|#...#|#...#|#..#.|###..",
    "E": "#####|#....|#....|####.|#....|#....|#####",
    "F": "#####|#....|#....|####.|#....|#....|#....",
    "G": ".###.|#...#|#....|#.###|#...#|#...#|.####",
    "H": "#...#|#...#|#...#|#####|#...#|#...#|#...#",
    "I": ".###.|..#..|..#..|..#..|..#..|..#..|.###.",
    "J": "..###|...#.|...#.|...#.|...#.|#..#.|.##..",
    "K": "#...#|#..#.|#.#..|##...|#.#..|#..#.|#...#",
    "L": "#....|#....|#....|#....|#....|#....|#####",
    "M": "#...#|##.##|#.#.#|#.#.#|#...#|#...#|#...#",
    "N": "#...#|#...#|##..#|#.#.#|#..##|#...#|#...#",
    "O": ".###.|#...#|#...#|#...#|#...#|#...#|.###.",
    "P": "####.|#...#|#...#|####.|#....|#....|#....",
    "Q": ".###.|#...#|#...#|#...#|#.#.#|#..#.|.##.#",
    "R": "####.|#...#|#...#|####.|#.#..|#..#.|#...#",
    "S": ".####|#....|#....|.###.|....#|....#|####.",
    "T": "#####|..#..|..#..|..#..|..#..|..#..|..#..",
    "U": "#...#|#...#|#...#|#...#|#...#|#...#|.###.",
    "V": "#...#|#...#|#...#|#...#|#...#|.#.#.|..#..",
    "W": "#...#|#...#|#...#|#.#.#|#.#.#|#.#.#|.#.#.",
    "X": "#...#|#...#|.#.#.|..#..|.#.#.|#...#|#...#",
    "Y": "#...#|#...#|.#.#.|..#..|..#..|..#..|..#..",
    "Z": "#####|....#|...#.|..#..|.#...|#....|#####",
    "0": ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.",
    "1": "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
    "2": ".###.|#...#|....#|...#.|..#..|.#...|#####",
    "3": "#####|...#.|..#..|...#.|....#|#...#|.###.",
    "4": "...#.|..##.|.#.#.|#..#.|#####|...#.|...#.",
    "5": "#####|#....|####.|....#|....#|#...#|.###.",
    "6": "..##.|.#...|#....|####.|#...#|#...#|.###.",
    "7": "#####|....#|...#.|..#..|.#...|.#...|.#...",
    "8": ".###.|#...#|#...#|.###.|#...#|#...#|.###.",
    "9": ".###.|#...#|#...#|.####|....#|...#.|.##..",
    "_": ".....|.....|.....|.....|.....|.....|#####",
    "-": ".....|.....|.....|#####|.....|.....|.....",
    ".": ".....|.....|.....|.....|.....|.##..|.##..",
    ",": ".....|.....|.....|.....|.##..|..#..|.#...",
    ":": ".....|.##..|.##..|.....|.##..|.##..|.....",
    "%": "##...|##..#|...#.|..#..|.#...|#..##|...##",
    "=": ".....|.....|#####|.....|#####|.....|.....",
    "+": ".....|..#..|..#..|#####|..#..|..#..|.....",
    "(": "...#.|..#..|.#...|.#...|.#...|..#..|...#.",
    ")": ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
    "/": ".....|....#|...#.|..#..|.#...|#....|.....",
    "?": ".###.|#...#|....#|...#.|..#..|.....|..#..",
    "#": ".#.#.|.#.#.|#####|.#.#.|#####|.#.#.|.#.#.",
    "'": "..#..|..#..|.#...|.....|.....|.....|.....",
}


def _parse(rows: str) -> np.ndarray:
    """One glyph string as a (7, 5) bool mask."""
    return np.array([[c == "#" for c in row] for row in rows.split("|")], dtype=bool)


GLYPHS = {ch: _parse(rows) for ch, rows in _GLYPHS.items()}


def text_mask(text: str, scale: int = 2) -> np.ndarray:
    """Rasterise one line of text.

    Returns an (7*scale, len(text)*6*scale - scale) bool mask (one blank column
    between glyphs); empty text gives a (7*scale, 0) mask.
    """
    if not text:
        return np.zeros((GLYPH_H * scale, 0), dtype=bool)
    gap = np.zeros((GLYPH_H, 1), dtype=bool)
    parts = []
    for i, ch in enumerate(text.upper()):
        if i:
            parts.append(gap)
        parts.append(GLYPHS.get(ch, GLYPHS["?"]))
    line = np.concatenate(parts, axis=1)
    return np.repeat(np.repeat(line, scale, axis=0), scale, axis=1)


def text_size(text: str, scale: int = 2, line_gap: int = 3) -> tuple:
    """(height, width) in pixels of possibly multi-line ``text``."""
    lines = text.split("\n")
    width = max(text_mask(line, scale).shape[1] for line in lines)
    height = len(lines) * GLYPH_H * scale + (len(lines) - 1) * line_gap * scale
    return height, width


def draw_text(image: np.ndarray, text: str, top: int, centre_x: int, colour,
              scale: int = 2, line_gap: int = 3) -> None:
    """Stamp multi-line ``text`` into ``image`` (H, W, 3) uint8, lines centred on ``centre_x``.

    Ink falling outside the image is clipped.
    """
    y = top
    for line in text.split("\n"):
        mask = text_mask(line, scale)
        x = centre_x - mask.shape[1] // 2
        _stamp(image, mask, y, x, colour)
        y += (GLYPH_H + line_gap) * scale


def _stamp(image: np.ndarray, mask: np.ndarray, top: int, left: int, colour) -> None:
    """Paint ``colour`` into (H, W, 3) ``image`` where the (h, w) ``mask`` placed at (top, left) is set."""
    h_img, w_img = image.shape[:2]
    y0, x0 = max(top, 0), max(left, 0)
    y1 = min(top + mask.shape[0], h_img)
    x1 = min(left + mask.shape[1], w_img)
    if y1 <= y0 or x1 <= x0:
        return
    sub = mask[y0 - top:y1 - top, x0 - left:x1 - left]
    image[y0:y1, x0:x1][sub] = colour
