"""Figures as SVG text, without a plotting library: the subset of matplotlib's Figure and Axes API
that the run's figures use (runtime/report/figures.py: ``plot``, ``semilogy``, titles and labels,
limits, ``text`` in axes coordinates, ``axvline``/``axhline``, ``annotate``, a figure legend), so
that the same figure code draws a PNG with matplotlib (for slides, ``simulate --png``) or an SVG for
the report, in a few milliseconds instead of half a second a figure.

Frames and units: a figure is ``size`` inches at :data:`DPI` pixels an inch (the decimation's pixel
columns, runtime/report/decimate.py, are counted at the same DPI), text sizes in points as
matplotlib's (drawn at 100/72 px a point). Layout: fixed allowances around each axes (the tick
labels, the axis labels, the titles measured by their line count) and the legend under the axes,
as :func:`runtime.report.figures.fixed_layout` places matplotlib's; text widths are estimated at
:data:`CHAR_WIDTH` of the font size a character (a sans-serif's average), so a label that would
leave the canvas is found by :func:`SvgFigure.text_outside` without a renderer. Autoscaling is
matplotlib's: the data's range and 5 % margins on each side. The output is deterministic (every
number written to 0.01 px; no ids from memory).
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: pixels per inch (as figures.DPI)
DPI = 100
#: px per typographic point
PT = DPI / 72.0
#: matplotlib's default colour cycle (tab10), for "C0".."C9"
CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
         "#17becf")
#: the average width of a character as a fraction of the font size (sans-serif)
CHAR_WIDTH = 0.56
#: the allowances of the layout [px]: y tick labels and label left of each axes, x tick labels under
#: it, the x label, right of the last column, and the padding
Y_LABELS, X_TICKS, X_LABEL, RIGHT, PAD = 95.0, 22.0, 24.0, 32.0, 12.0
TICK_FONT, LABEL_FONT, TITLE_FONT, SUPTITLE_FONT = 8.0, 9.0, 9.0, 12.0


def colour(value: str | None) -> str:
    """An SVG colour of a matplotlib one: "C3", a grey level "0.3", a single letter, or as given."""
    if value is None:
        return CYCLE[0]
    if value.startswith("C") and value[1:].isdigit():
        return CYCLE[int(value[1:]) % len(CYCLE)]
    try:
        level = float(value)
    except ValueError:
        named = {"k": "#000000", "w": "#ffffff", "r": "#ff0000", "b": "#0000ff", "g": "#008000"}
        return named.get(value, value)
    grey = round(255 * min(max(level, 0.0), 1.0))
    return f"#{grey:02x}{grey:02x}{grey:02x}"


def dashes(style, width_px: float) -> str:
    """The stroke-dasharray of a matplotlib line style ('' for solid)."""
    unit = max(width_px, 1.0)
    if style in (None, "-", "solid"):
        return ""
    if style in ("--", "dashed"):
        pattern: Sequence[float] = (3.7, 1.6)
    elif style in ("-.", "dashdot"):
        pattern = (6.4, 1.6, 1.0, 1.6)
    elif style in (":", "dotted"):
        pattern = (1.0, 1.65)
    elif isinstance(style, tuple):
        pattern = style[1]
    else:
        return ""
    return " ".join(f"{v * unit:.2f}" for v in pattern)


def _f(v: float) -> str:
    return f"{v:.2f}"


def text_width(text: str, size_pt: float) -> float:
    """The estimated width [px] of the longest line of ``text`` at ``size_pt``."""
    return max((len(line) for line in text.split("\n")), default=0) * CHAR_WIDTH * size_pt * PT


def nice_ticks(low: float, high: float, most: int = 8) -> list[float]:
    """Round ticks within [low, high] (1, 2, 2.5 or 5 times a power of ten apart): the finest such
    spacing that gives at most ``most`` ticks."""
    if not (math.isfinite(low) and math.isfinite(high)) or high <= low:
        return [low] if math.isfinite(low) else []
    power = 10.0 ** math.floor(math.log10((high - low) / most))
    for step in (m * power * scale for scale in (1.0, 10.0, 100.0) for m in (1.0, 2.0, 2.5, 5.0)):
        first = math.ceil(low / step - 1e-9)
        last = math.floor(high / step + 1e-9)
        if last - first + 1 <= most:
            return [k * step for k in range(first, last + 1)]
    return [low, high]


def tick_label(value: float, step: float) -> str:
    """A tick's label at the precision its spacing needs ('0' for a rounding error of zero)."""
    if abs(value) < 1e-9 * max(abs(step), 1e-300):
        return "0"
    magnitude = max(abs(value), abs(step))
    if magnitude >= 1e5 or magnitude < 1e-3:
        return f"{value:.3g}"
    decimals = 0
    while decimals < 8 and abs(step * 10**decimals - round(step * 10**decimals)) > 1e-6:
        decimals += 1
    return f"{value:.{decimals}f}"


@dataclass
class SvgLine:
    """One plotted series (matplotlib's Line2D as far as the figures read it)."""

    x: np.ndarray
    y: np.ndarray
    color: str
    linestyle: object = "-"
    linewidth: float = 1.5
    marker: str | None = None
    markersize: float = 6.0
    markevery: Sequence[int] | None = None
    markerfacecolor: str | None = None
    label: str | None = None

    def get_color(self) -> str:
        return self.color

    def get_label(self) -> str:
        return self.label if self.label is not None else "_nolegend_"

    def get_xdata(self) -> np.ndarray:
        return self.x

    def get_ydata(self) -> np.ndarray:
        return self.y


#: the marker of "axes fraction" coordinates (matplotlib's ax.transAxes)
AXES_FRACTION = "axes fraction"


@dataclass
class SvgAxes:
    """One axes of a figure (matplotlib's Axes API as far as the figures use it)."""

    figure: SvgFigure
    row: int
    col: int
    lines: list[SvgLine] = field(default_factory=list)
    hlines: list[tuple[float, dict]] = field(default_factory=list)
    vlines: list[tuple[float, dict]] = field(default_factory=list)
    texts: list[dict] = field(default_factory=list)
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    xlim: tuple[float, float] | None = None
    ylim: tuple[float, float] | None = None
    log_y: bool = False
    visible: bool = True
    show_x_ticks: bool = True
    _cycle: int = 0

    transAxes = AXES_FRACTION  # matplotlib's name

    # -- drawing ------------------------------------------------------------------------------------
    def plot(self, x, y, fmt: str | None = None, *, label: str | None = None, color: str | None = None,
             ls=None, linestyle=None, lw: float | None = None, linewidth: float | None = None,
             marker: str | None = None, ms: float | None = None, markersize: float | None = None,
             markevery=None, markerfacecolor: str | None = None, **_: object) -> list[SvgLine]:
        style = ls if ls is not None else linestyle
        if fmt is not None:  # "-", ":", "." and the like
            marker = marker or ("." if "." in fmt else None)
            style = style or (fmt.replace(".", "") or "none")
        if color is None:
            color = f"C{self._cycle % 10}"
            self._cycle += 1
        xs, ys = np.atleast_1d(np.asarray(x, dtype=float)), np.atleast_1d(np.asarray(y, dtype=float))
        line = SvgLine(xs, ys, color, style if style is not None else "-",
                       lw if lw is not None else (linewidth or 1.5), marker,
                       ms if ms is not None else (markersize or 6.0), markevery, markerfacecolor, label)
        self.lines.append(line)
        return [line]

    def semilogy(self, x, y, **kwargs) -> list[SvgLine]:
        self.log_y = True
        return self.plot(x, y, **kwargs)

    def axhline(self, y: float, color: str = "k", ls="-", lw: float = 1.0, label: str | None = None,
                **_: object) -> None:
        self.hlines.append((float(y), {"color": color, "ls": ls, "lw": lw}))
        if label is not None:
            self.lines.append(SvgLine(np.array([]), np.array([]), color, ls, lw, label=label))

    def axvline(self, x: float, color: str = "k", ls="-", lw: float = 1.0, **_: object) -> None:
        self.vlines.append((float(x), {"color": color, "ls": ls, "lw": lw}))

    def text(self, x: float, y: float, s: str, transform=None, ha: str = "left", va: str = "baseline",
             fontsize: float = 10.0, color: str = "k", bbox: dict | None = None, **_: object) -> None:
        self.texts.append({"x": float(x), "y": float(y), "s": str(s), "fraction": transform == AXES_FRACTION,
                           "ha": ha, "va": va, "size": float(fontsize), "color": color,
                           "bbox": bbox is not None})

    def annotate(self, s: str, xy: tuple[float, float], xytext: tuple[float, float] = (0.0, 0.0),
                 textcoords: str = "offset points", fontsize: float = 10.0, color: str = "k",
                 **_: object) -> None:
        self.texts.append({"x": float(xy[0]), "y": float(xy[1]), "s": str(s), "fraction": False,
                           "dx": xytext[0] * PT, "dy": xytext[1] * PT, "ha": "left", "va": "bottom",
                           "size": float(fontsize), "color": color, "bbox": False})

    def grid(self, *_: object, **__: object) -> None:
        """Grid lines are always drawn (light, at the ticks)."""

    # -- labels and limits -------------------------------------------------------------------------------
    def set_title(self, text: str, fontsize: float | None = None, **_: object) -> None:
        self.title = str(text)

    def set_xlabel(self, text: str, **_: object) -> None:
        self.xlabel = str(text)

    def set_ylabel(self, text: str, **_: object) -> None:
        self.ylabel = str(text)

    def set_xlim(self, low: float, high: float | None = None) -> None:
        if high is None:
            low, high = low
        self.xlim = (float(low), float(high))

    def set_ylim(self, low: float, high: float | None = None) -> None:
        if high is None:
            low, high = low
        self.ylim = (float(low), float(high))

    def get_xlim(self) -> tuple[float, float]:
        return self.xlim if self.xlim is not None else self._auto(0)

    def get_ylim(self) -> tuple[float, float]:
        return self.ylim if self.ylim is not None else self._auto(1)

    def _auto(self, axis: int) -> tuple[float, float]:
        """matplotlib's autoscale: the finite data's range with 5 % margins (log: in decades)."""
        values = [line.x if axis == 0 else line.y for line in self.lines if line.x.size]
        data = np.concatenate(values) if values else np.array([])
        data = data[np.isfinite(data)]
        if axis == 1 and self.log_y:
            data = data[data > 0]
        if data.size == 0:
            return (0.0, 1.0) if not (axis == 1 and self.log_y) else (0.1, 10.0)
        low, high = float(data.min()), float(data.max())
        if axis == 1 and self.log_y:
            a, b = math.log10(low), math.log10(high)
            pad = 0.05 * (b - a) if b > a else 0.5
            return 10 ** (a - pad), 10 ** (b + pad)
        if high == low:
            pad = 0.05 * abs(low) if low else 0.05
            return low - pad, high + pad
        pad = 0.05 * (high - low)
        return low - pad, high + pad

    def get_lines(self) -> list[SvgLine]:
        return [line for line in self.lines if line.x.size]

    def get_legend_handles_labels(self) -> tuple[list[SvgLine], list[str]]:
        shown = [line for line in self.lines if line.label and not line.label.startswith("_")]
        return shown, [line.label for line in shown]

    def get_figure(self) -> SvgFigure:
        return self.figure

    def set_visible(self, visible: bool) -> None:
        self.visible = bool(visible)

    def get_visible(self) -> bool:
        return self.visible


@dataclass
class SvgFigure:
    """A grid of :class:`SvgAxes` with a title and a legend under them; :meth:`to_svg` draws it."""

    width_in: float
    height_in: float
    rows: int
    cols: int
    sharex: bool = False
    axes_grid: list[list[SvgAxes]] = field(default_factory=list)
    suptitle_text: str = ""
    legend_entries: list[tuple[SvgLine, str]] = field(default_factory=list)
    legend_columns: int = 1
    legend_title: str | None = None

    is_svg = True

    def __post_init__(self) -> None:
        self.axes_grid = [[SvgAxes(self, r, c) for c in range(self.cols)] for r in range(self.rows)]

    @property
    def axes(self) -> list[SvgAxes]:
        return [ax for row in self.axes_grid for ax in row]

    def get_figwidth(self) -> float:
        return self.width_in

    def get_layout_engine(self) -> None:
        return None

    def suptitle(self, text: str, **_: object) -> None:
        self.suptitle_text = str(text)

    def legend(self, handles: Sequence[SvgLine], labels: Sequence[str], ncol: int = 1, title: str | None = None,
               **_: object) -> None:
        self.legend_entries = list(zip(handles, labels, strict=True))
        self.legend_columns = max(1, int(ncol))
        self.legend_title = title

    # -- layout --------------------------------------------------------------------------------------
    def _title_height(self, row: int) -> float:
        lines = max((ax.title.count("\n") + 1 for ax in self.axes_grid[row] if ax.visible and ax.title),
                    default=0)
        return lines * TITLE_FONT * PT * 1.25

    def _legend_height(self) -> float:
        if not self.legend_entries:
            return 0.0
        rows = math.ceil(len(self.legend_entries) / self.legend_columns) + (1 if self.legend_title else 0)
        return rows * 7.0 * PT * 1.45 + 8.0

    def layout(self) -> list[list[tuple[float, float, float, float]]]:
        """Each axes' box (x0, y0, width, height) in px, y down from the top."""
        width, height = self.width_in * DPI, self.height_in * DPI
        top = PAD + (SUPTITLE_FONT * PT * 1.3 if self.suptitle_text else 0.0) + PAD + self._title_height(0) + (
            PAD if self._title_height(0) else 0.0)
        legend = self._legend_height()
        bottom = X_TICKS + X_LABEL + PAD + legend + (PAD if legend else 0.0)
        labelled_above = any(ax.xlabel for ax in self.axes if ax.row < self.rows - 1 and ax.visible)
        gap = X_TICKS + (X_LABEL if labelled_above else 0.0) + PAD + max(
            (self._title_height(r) for r in range(1, self.rows)), default=0.0) + PAD
        axes_height = (height - top - bottom - (self.rows - 1) * gap) / self.rows
        axes_width = (width - Y_LABELS - RIGHT - (self.cols - 1) * Y_LABELS) / self.cols
        return [[(Y_LABELS + c * (axes_width + Y_LABELS), top + r * (axes_height + gap), axes_width,
                  axes_height) for c in range(self.cols)] for r in range(self.rows)]

    # -- drawing --------------------------------------------------------------------------------------
    def to_svg(self) -> str:
        """The figure as a standalone SVG document."""
        width, height = self.width_in * DPI, self.height_in * DPI
        boxes = self.layout()
        out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_f(width)}" height="{_f(height)}" '
               f'viewBox="0 0 {_f(width)} {_f(height)}" font-family="DejaVu Sans, Arial, sans-serif">',
               f'<rect width="{_f(width)}" height="{_f(height)}" fill="#ffffff"/>']
        if self.suptitle_text:
            out.append(_text(width / 2, PAD + SUPTITLE_FONT * PT, self.suptitle_text, SUPTITLE_FONT, "middle"))
        for r, row in enumerate(self.axes_grid):
            for c, ax in enumerate(row):
                if ax.visible:
                    ax.show_x_ticks = not (self.sharex and r < self.rows - 1)
                    out.append(_draw_axes(ax, boxes[r][c], f"a{r}_{c}"))
        out.append(self._draw_legend(width, height))
        out.append("</svg>")
        return "\n".join(part for part in out if part) + "\n"

    def _draw_legend(self, width: float, height: float) -> str:
        if not self.legend_entries:
            return ""
        size = 7.0
        line_height = size * PT * 1.45
        cols = self.legend_columns
        widths = [34.0 + text_width(label, size) + 14.0 for _, label in self.legend_entries]
        column_width = max(widths)
        total = cols * column_width
        x0 = (width - total) / 2
        rows = math.ceil(len(self.legend_entries) / cols)
        y = height - PAD - (rows + (1 if self.legend_title else 0)) * line_height
        out = []
        if self.legend_title:
            out.append(_text(width / 2, y + line_height * 0.75, self.legend_title, size, "middle"))
            y += line_height
        for j, (line, label) in enumerate(self.legend_entries):
            r, c = divmod(j, cols)
            x, yy = x0 + c * column_width, y + r * line_height + line_height / 2
            out.append(_polyline([(x, yy), (x + 26.0, yy)], line))
            if line.marker:
                out.append(_marker(x + 13.0, yy, line))
            out.append(_text(x + 32.0, yy + size * PT * 0.35, label, size, "start"))
        return "\n".join(out)

    def text_outside(self) -> list[str]:
        """Every label whose estimated box leaves the canvas (empty when none does)."""
        width, height = self.width_in * DPI, self.height_in * DPI
        boxes = self.layout()
        out = []
        if self.suptitle_text and text_width(self.suptitle_text, SUPTITLE_FONT) > width:
            out.append(self.suptitle_text)
        for r, row in enumerate(self.axes_grid):
            for c, ax in enumerate(row):
                _, y0, w, h = boxes[r][c]
                if not ax.visible:
                    continue
                if ax.title and (text_width(ax.title, TITLE_FONT) > w + 2 * Y_LABELS):
                    out.append(ax.title)
                if ax.ylabel and text_width(ax.ylabel, LABEL_FONT) > h + 40:
                    out.append(ax.ylabel)
                if y0 + h + X_TICKS + (X_LABEL if ax.xlabel else 0) > height:
                    out.append(f"x labels of axes {r},{c}")
        widths = [34.0 + text_width(label, 7.0) + 14.0 for _, label in self.legend_entries]
        if widths and self.legend_columns * max(widths) > width:
            out.append("the legend")
        return out


def new_svg_figure(rows: int, cols: int, size: tuple[float, float], sharex: bool | str = False,
                   layout: str | None = None) -> tuple[SvgFigure, np.ndarray]:
    """(figure, axes as a rows x cols array): :func:`runtime.report.figures.new_figure`'s signature."""
    fig = SvgFigure(float(size[0]), float(size[1]), rows, cols, bool(sharex))
    grid = np.empty((rows, cols), dtype=object)
    for r in range(rows):
        for c in range(cols):
            grid[r, c] = fig.axes_grid[r][c]
    return fig, grid


# -- primitives ------------------------------------------------------------------------------------------
def _text(x: float, y: float, text: str, size_pt: float, anchor: str, fill: str = "#222222",
          rotate: bool = False) -> str:
    lines = text.split("\n")
    size = size_pt * PT
    transform = f' transform="rotate(-90 {_f(x)} {_f(y)})"' if rotate else ""
    if len(lines) == 1:
        return (f'<text x="{_f(x)}" y="{_f(y)}" font-size="{_f(size)}" text-anchor="{anchor}" fill="{fill}"'
                f"{transform}>{html.escape(text)}</text>")
    spans = "".join(f'<tspan x="{_f(x)}" dy="{_f(0 if i == 0 else size * 1.2)}">{html.escape(line)}</tspan>'
                    for i, line in enumerate(lines))
    return (f'<text x="{_f(x)}" y="{_f(y - size * 1.2 * (len(lines) - 1))}" font-size="{_f(size)}" '
            f'text-anchor="{anchor}" fill="{fill}"{transform}>{spans}</text>')


def _stroke(color: str, width_pt: float, style) -> str:
    width = width_pt * PT
    dash = dashes(style, width)
    return (f'fill="none" stroke="{colour(color)}" stroke-width="{_f(width)}"'
            + (f' stroke-dasharray="{dash}"' if dash else "") + ' stroke-linejoin="round"')


def _polyline(points: Sequence[tuple[float, float]], line: SvgLine) -> str:
    if line.linestyle in ("none", "None", "") or len(points) < 2:
        return ""
    text = " ".join(f"{_f(x)},{_f(y)}" for x, y in points)
    return f'<polyline points="{text}" {_stroke(line.color, line.linewidth, line.linestyle)}/>'


def _marker(x: float, y: float, line: SvgLine) -> str:
    r = line.markersize * PT / 2
    stroke = colour(line.color)
    fill = "none" if line.markerfacecolor == "none" else stroke
    common = f'fill="{fill}" stroke="{stroke}" stroke-width="1"'
    kind = line.marker
    if kind == "o" or kind == ".":
        radius = r if kind == "o" else max(r * 0.5, 1.0)
        return f'<circle cx="{_f(x)}" cy="{_f(y)}" r="{_f(radius)}" {common}/>'
    if kind == "s":
        return f'<rect x="{_f(x - r)}" y="{_f(y - r)}" width="{_f(2 * r)}" height="{_f(2 * r)}" {common}/>'
    if kind in ("^", "v"):
        s = -1.0 if kind == "^" else 1.0
        points = f"{_f(x - r)},{_f(y - s * r)} {_f(x + r)},{_f(y - s * r)} {_f(x)},{_f(y + s * r)}"
        return f'<polygon points="{points}" {common}/>'
    if kind == "d":
        points = f"{_f(x)},{_f(y - r)} {_f(x + 0.7 * r)},{_f(y)} {_f(x)},{_f(y + r)} {_f(x - 0.7 * r)},{_f(y)}"
        return f'<polygon points="{points}" {common}/>'
    if kind == "x":
        return (f'<path d="M{_f(x - r)},{_f(y - r)}L{_f(x + r)},{_f(y + r)}M{_f(x - r)},{_f(y + r)}'
                f'L{_f(x + r)},{_f(y - r)}" stroke="{stroke}" stroke-width="1" fill="none"/>')
    return ""


def _draw_axes(ax: SvgAxes, box: tuple[float, float, float, float], clip_id: str) -> str:
    x0, y0, w, h = box
    xlo, xhi = ax.get_xlim()
    ylo, yhi = ax.get_ylim()
    if ax.log_y:
        ylo, yhi = math.log10(max(ylo, 1e-300)), math.log10(max(yhi, 1e-300))

    def px(x: np.ndarray) -> np.ndarray:
        return x0 + (np.asarray(x, float) - xlo) / ((xhi - xlo) or 1.0) * w

    def py(y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, float)
        if ax.log_y:
            y = np.log10(np.where(y > 0, y, np.nan))
        return y0 + h - (y - ylo) / ((yhi - ylo) or 1.0) * h

    out = [f'<clipPath id="{clip_id}"><rect x="{_f(x0)}" y="{_f(y0)}" width="{_f(w)}" height="{_f(h)}"/>'
           "</clipPath>"]
    # grid and ticks
    xt = nice_ticks(xlo, xhi)
    x_step = xt[1] - xt[0] if len(xt) > 1 else 1.0
    for t in xt:
        x = float(px(t))
        out.append(f'<line x1="{_f(x)}" y1="{_f(y0)}" x2="{_f(x)}" y2="{_f(y0 + h)}" stroke="#dddddd" '
                   'stroke-width="0.8"/>')
        if ax.show_x_ticks:
            out.append(_text(x, y0 + h + 4 + TICK_FONT * PT, tick_label(t, x_step), TICK_FONT, "middle"))
    if ax.log_y:
        yt = [float(k) for k in range(math.ceil(ylo - 1e-9), math.floor(yhi + 1e-9) + 1)]
        labels = [f"1e{int(k)}" if abs(k) >= 3 else f"{10 ** k:g}" for k in yt]
        y_positions = [y0 + h - (k - ylo) / ((yhi - ylo) or 1.0) * h for k in yt]
    else:
        yt = nice_ticks(ylo, yhi, 6)
        y_step = yt[1] - yt[0] if len(yt) > 1 else 1.0
        labels = [tick_label(t, y_step) for t in yt]
        y_positions = [float(py(t)) for t in yt]
    for y, label in zip(y_positions, labels, strict=True):
        out.append(f'<line x1="{_f(x0)}" y1="{_f(y)}" x2="{_f(x0 + w)}" y2="{_f(y)}" stroke="#dddddd" '
                   'stroke-width="0.8"/>')
        out.append(_text(x0 - 4, y + TICK_FONT * PT * 0.35, label, TICK_FONT, "end"))
    out.append(f'<g clip-path="url(#{clip_id})">')
    for value, style in ax.hlines:
        y = float(py(value))
        out.append(f'<line x1="{_f(x0)}" y1="{_f(y)}" x2="{_f(x0 + w)}" y2="{_f(y)}" '
                   f'{_stroke(style["color"], style["lw"], style["ls"])}/>')
    for value, style in ax.vlines:
        x = float(px(value))
        out.append(f'<line x1="{_f(x)}" y1="{_f(y0)}" x2="{_f(x)}" y2="{_f(y0 + h)}" '
                   f'{_stroke(style["color"], style["lw"], style["ls"])}/>')
    for line in ax.get_lines():
        xs, ys = px(line.x), py(line.y)
        finite = np.isfinite(xs) & np.isfinite(ys)
        points = list(zip(xs[finite].tolist(), ys[finite].tolist(), strict=True))
        out.append(_polyline(points, line))
        if line.marker:
            marks = range(len(line.x)) if line.markevery is None else line.markevery
            out += [_marker(float(xs[i]), float(ys[i]), line) for i in marks if finite[i]]
    out.append("</g>")
    out.append(f'<rect x="{_f(x0)}" y="{_f(y0)}" width="{_f(w)}" height="{_f(h)}" fill="none" stroke="#333333" '
               'stroke-width="0.8"/>')
    for t in ax.texts:
        if t["fraction"]:
            x, y = x0 + t["x"] * w, y0 + (1 - t["y"]) * h
        else:
            x, y = float(px(t["x"])) + t.get("dx", 0.0), float(py(t["y"])) - t.get("dy", 0.0)
        size = t["size"] * PT
        y += {"top": size * 0.9, "center": size * 0.35, "bottom": 0.0}.get(t["va"], 0.0)
        anchor = {"left": "start", "center": "middle", "right": "end"}[t["ha"]]
        if t["bbox"]:
            tw = text_width(t["s"], t["size"])
            left = x if anchor == "start" else x - tw / 2 if anchor == "middle" else x - tw
            out.append(f'<rect x="{_f(left - 1)}" y="{_f(y - size * 0.9)}" width="{_f(tw + 2)}" '
                       f'height="{_f(size * 1.15)}" fill="#ffffff" fill-opacity="0.7"/>')
        out.append(_text(x, y, t["s"], t["size"], anchor, colour(t["color"])))
    if ax.title:
        out.append(_text(x0 + w / 2, y0 - 5, ax.title, TITLE_FONT, "middle"))
    if ax.xlabel:
        out.append(_text(x0 + w / 2, y0 + h + X_TICKS + X_LABEL * 0.55, ax.xlabel, LABEL_FONT, "middle"))
    if ax.ylabel:
        out.append(_text(x0 - Y_LABELS + 14, y0 + h / 2, ax.ylabel, LABEL_FONT, "middle", rotate=True))
    return "\n".join(part for part in out if part)
