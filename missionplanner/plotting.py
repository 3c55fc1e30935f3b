"""Every picture the project draws, in one place: maps, planning runs, planned vs flown.

- `plot_maps`: the objective and constraint maps of a `MapSet` (``missionplanner maps --plot``);
- `plot_plan`: a planning run's Pareto set, top view and altitude profiles (``missionplanner plan --plot``,
  ``ground-station run``);
- `plot_comparison`: a mission planned vs flown (``ground-station replay --flight … --plot``);
- `plot_corridors`: how many of a batch's selected paths cross each cell (``missionplanner batch``);
- the parts they share: `underlay` (the street, water and building masks a `MapSet` or a run log
  carries in its metadata), `underlay_image` (those masks as an RGB image), `add_geodetic_axes`
  (longitude and latitude beside the metre axes) and `colour_norm` (a colour scale chosen from the data).

Matplotlib (and the map builder, for `underlay`) is imported inside the functions that draw: a
command that draws nothing does not pay for it. Every PNG is written to a temporary name, then renamed
(`missionplanner.fileio.save_figure`).

These functions lived in `missionplanner.maps`, `missionplanner.planner` and `ground_station.replay`;
the old names still work for one release, with a `DeprecationWarning`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError
from missionplanner.fileio import save_figure
from missionplanner.objectives import OBJECTIVES

if TYPE_CHECKING:
    from missionplanner.grids import GridMap, MapSet
    from missionplanner.planner.result import PlanResult

__all__ = ["STREET_RGB", "WATER_RGB", "add_geodetic_axes", "colour_norm", "plot_comparison", "plot_corridors",
           "plot_maps", "plot_plan", "underlay", "underlay_image"]

# The names each module held before they moved here (issue 16): its module-level ``__getattr__`` hands
# them out through `moved_attribute` for one release, so that this module needs no import of them.
MOVED = {
    "missionplanner.maps": ("STREET_RGB", "WATER_RGB", "add_geodetic_axes", "colour_norm", "plot_maps",
                            "underlay", "underlay_image"),
    "missionplanner.planner": ("plot_plan",),
    "ground_station.replay": ("plot_comparison",),
}


def moved_attribute(module: str, name: str) -> Any:
    """``name`` of this module for an old ``module.name`` that moved here, with a `DeprecationWarning`;
    `AttributeError` for any other name (the module-level ``__getattr__`` of ``module`` calls it).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     moved_attribute("missionplanner.planner", "plot_plan") is plot_plan
    True
    >>> print(caught[0].message)
    missionplanner.planner.plot_plan moved to missionplanner.plotting.plot_plan; the old name goes in the next release
    >>> moved_attribute("missionplanner.planner", "plan_pth")
    Traceback (most recent call last):
        ...
    AttributeError: module 'missionplanner.planner' has no attribute 'plan_pth'
    """
    if name not in MOVED.get(module, ()):
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    # stacklevel 3: past this function and the module's __getattr__, to the line that used the old name
    warnings.warn(f"{module}.{name} moved to missionplanner.plotting.{name}; the old name goes in the next "
                  "release", DeprecationWarning, stacklevel=3)
    return globals()[name]


# --- shared parts -----------------------------------------------------------------------------------------

def underlay(metadata: Any) -> dict[str, np.ndarray]:
    """The masks of ``metadata["underlay"]`` that are there and readable, by name."""
    from missionplanner.maps import unpack_mask  # the map builder's stack: only when a picture is drawn

    raw = metadata.get("underlay", {}) if isinstance(metadata, dict) else {}
    out = {}
    for name, doc in (raw.items() if isinstance(raw, dict) else []):
        mask = unpack_mask(doc)
        if mask is not None:
            out[name] = mask
    return out


#: the underlay's water and street colours (RGB, 0-1), for legends that name them
WATER_RGB = (0.62, 0.79, 0.90)
STREET_RGB = (0.99, 0.87, 0.62)


def underlay_image(masks: dict[str, np.ndarray], height: Any = None, *, vmax: float | None = None
                   ) -> np.ndarray:
    """An RGB image ``(ny, nx, 3)`` for ``imshow(origin="lower")``: water blue, streets pale orange,
    buildings grey (darker = taller, from ``height`` when given), the rest white.

    Examples
    --------
    >>> water = np.zeros((4, 3), dtype=bool); water[0, 0] = True
    >>> img = underlay_image({"water": water})
    >>> img.shape, tuple(img[0, 0]) == WATER_RGB, img[2, 3].tolist()
    ((3, 4, 3), True, [1.0, 1.0, 1.0])
    """
    shapes = [m.shape for m in masks.values()] + ([np.shape(height)] if height is not None else [])
    if not shapes:
        raise ValueError("underlay_image: no mask and no height map")
    img = np.ones((*shapes[0], 3))
    for name, rgb in (("water", WATER_RGB), ("streets", STREET_RGB)):
        if name in masks:
            img[masks[name]] = rgb
    built = masks.get("buildings")
    if height is not None:
        h = np.asarray(height, dtype=float)
        built = h > 0 if built is None else built | (h > 0)
        top = float(vmax) if vmax else max(float(h.max()), 1.0)
        grey = 0.82 - 0.62 * np.clip(h / top, 0.0, 1.0)  # roof 0 m light grey, the tallest near black
        img[built] = grey[built][:, None]
    elif built is not None:
        img[built] = 0.55
    return img.transpose(1, 0, 2)



def add_geodetic_axes(ax: Any, frame: Any, *, dx: float = 0.0, dy: float = 0.0) -> None:
    """Longitude (top) and latitude (right) ticks on a local-metre axes; ``dx``, ``dy`` shift the plot's
    x, y to the frame's (plot x + dx = frame x). Read along the box's middle lines, where the transverse
    Mercator frame is exact; a city box bends them by far less than a tick."""
    lx, ly = float(frame.size[0]), float(frame.size[1])
    lat_mid, lon_mid, _ = (float(v) for v in frame.to_geodetic(lx / 2, ly / 2, 0.0))

    def x_to_lon(x: Any) -> Any:
        return np.asarray(frame.to_geodetic(np.asarray(x, dtype=float) + dx, np.full(np.shape(x), ly / 2), 0.0)[1])

    def lon_to_x(lon: Any) -> Any:
        return np.asarray(frame.to_local(np.full(np.shape(lon), lat_mid), np.asarray(lon, dtype=float), 0.0)[0]) - dx

    def y_to_lat(y: Any) -> Any:
        return np.asarray(frame.to_geodetic(np.full(np.shape(y), lx / 2), np.asarray(y, dtype=float) + dy, 0.0)[0])

    def lat_to_y(lat: Any) -> Any:
        return np.asarray(frame.to_local(np.asarray(lat, dtype=float), np.full(np.shape(lat), lon_mid), 0.0)[1]) - dy

    from matplotlib.ticker import FormatStrFormatter

    top = ax.secondary_xaxis("top", functions=(x_to_lon, lon_to_x))
    top.set_xlabel("longitude (°)", fontsize=8)
    right = ax.secondary_yaxis("right", functions=(y_to_lat, lat_to_y))
    right.set_ylabel("latitude (°)", fontsize=8)
    for axis in (top.xaxis, right.yaxis):
        axis.set_major_formatter(FormatStrFormatter("%.4f"))
    top.tick_params(labelsize=7)
    right.tick_params(labelsize=7)



def colour_norm(data: Any, *, levels: int = 10) -> tuple[Any, bool]:
    """A colour normalisation chosen from the data: linear over the full range, unless the middle 80 %
    of the values fill less than a third of it (one radio tower puts nearly the whole box at one end
    of a linear scale); then one colour step per decile. Returns the norm and whether it is by deciles."""
    from matplotlib.colors import BoundaryNorm, Normalize

    d = np.asarray(data, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0 or not float(d.max()) > float(d.min()):
        lo = float(d.min()) if d.size else 0.0
        return Normalize(lo - 0.5, lo + 0.5), False
    lo, hi = float(d.min()), float(d.max())
    p10, p90 = (float(v) for v in np.percentile(d, [10, 90]))
    if p90 - p10 >= (hi - lo) / 3:
        return Normalize(lo, hi), False
    edges = np.unique(np.percentile(d, np.linspace(0, 100, levels + 1)))
    if len(edges) < 3:
        return Normalize(lo, hi), False
    return BoundaryNorm(edges, ncolors=256), True



# --- the pictures ----------------------------------------------------------------------------------------

def plot_maps(maps: MapSet, path: str | Path, *, altitude: float | None = None) -> Path:
    """A PNG with each objective map at one altitude (default as the paper's Figs. 3-5: risk and noise
    at z = 0 m, radio at the antenna height z_R), the height map F_H, the obstacle map F_O and the
    buildings with the radio towers, with colour bars and metre axes. Written atomically.

    Parameters
    ----------
    maps : MapSet
        The maps to draw (`missionplanner.maps.maps_from_osm`).
    path : str or pathlib.Path
        The ``.png`` file to write.
    altitude : float, optional
        The height (m) of the objective maps' layer; default: the paper's heights above.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        ``path`` does not end in ``.png``.

    Examples
    --------
    The maps of a two-building block (`missionplanner.samples.block_maps`):

    >>> import tempfile
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> png = plot_maps(block_maps(tmp.name), Path(tmp.name) / "maps.png")
    >>> png.suffix, png.is_file()
    ('.png', True)
    >>> plot_maps(block_maps(tmp.name), Path(tmp.name) / "maps.jpg")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: plot file ....jpg: expected a .png name
    >>> tmp.cleanup()
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"plot file {path}: expected a .png name")
    spec = maps.spec
    lx, ly = spec.extent[:2]
    extent = (0.0, lx, 0.0, ly)
    # the paper's Figs. 3-5: risk and noise at z = 0 m, radio at the antenna height z_R
    z_obj = 0.0 if altitude is None else float(altitude)
    z_radio = float(maps.metadata.get("settings", {}).get("radio_tower_height", z_obj)) if altitude is None \
        else z_obj

    def layer(m: GridMap, z: float) -> tuple[np.ndarray, float]:
        k = int(np.clip(round(z / spec.resolution[2]), 0, spec.shape[2] - 1))
        return m.data[:, :, k], k * spec.resolution[2]

    panels = []
    for name, z, cmap in (("risk", z_obj, "Reds"), ("noise", z_obj, "Reds"), ("radio", z_radio, "Reds")):
        data, zk = layer(maps.objectives[name], z)
        panels.append((f"{name} F̃ at z = {zk:.0f} m", data, cmap, maps.objectives[name].metadata.get("unit", "")))
    panels.append(("building heights F_H (eq. 10)", maps.height.data, "viridis", "m"))
    panels.append(("obstacle map F_O (eq. 11)", maps.obstacle.data, "magma", "cells"))
    fig, axes = plt.subplots(2, 3, figsize=(16, 10), constrained_layout=True)
    for k, (ax, (title, data, cmap, unit)) in enumerate(zip(axes.flat, panels, strict=False)):
        # objective panels: the scale from the data (colour_norm); heights and F_O read best in metres
        # and cells on a linear scale
        norm, deciles = colour_norm(data) if k < 3 else (None, False)
        im = ax.imshow(data.T, origin="lower", extent=extent, cmap=cmap, interpolation="nearest", norm=norm)
        ax.set_title(title)
        ax.set_xlabel("x east [m]")
        ax.set_ylabel("y north [m]")
        bar = fig.colorbar(im, ax=ax, shrink=0.85, label=unit + (", one colour per decile" if deciles else ""))
        if deciles:
            bar.ax.tick_params(labelsize=7)
    ax = axes.flat[5]
    ax.imshow(maps.buildings.T, origin="lower", extent=extent, cmap="Greys", interpolation="nearest")
    towers = np.asarray(maps.metadata.get("towers_local", []), dtype=float).reshape(-1, 3)
    ax.scatter(towers[:, 0], towers[:, 1], marker="^", color="tab:blue", label="radio towers", zorder=3)
    xs = np.concatenate([[0.0, lx], towers[:, 0]])
    ys = np.concatenate([[0.0, ly], towers[:, 1]])
    pad = 0.05 * max(lx, ly)
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.add_patch(matplotlib.patches.Rectangle((0, 0), lx, ly, fill=False, edgecolor="tab:red", label="box"))
    ax.set_title("buildings and towers in the box")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    fig.suptitle(f"{maps.metadata.get('city', '')}: {lx:.0f} × {ly:.0f} × {spec.extent[2]:.0f} m, "
                 f"cells {' × '.join(f'{r:g}' for r in spec.resolution)} m   (© OpenStreetMap contributors)")
    return save_figure(fig, path, dpi=90)



def plot_plan(result: PlanResult, maps: MapSet, path: Any, *, selected: int | None = None,
              title: str | None = None) -> Path:
    """Picture of a run: the Pareto front as parallel coordinates in the objectives' units (seeds and
    selection drawn on top), the paths over buildings, streets and water with latitude/longitude (top
    view), the altitude profiles over the share of the horizontal distance flown, and the selection's
    figures. Written to a temporary name, then renamed.

    Returns
    -------
    pathlib.Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.patheffects as pe
    import matplotlib.pyplot as plt
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    from missionplanner.objectives.registry import OBJECTIVE_TERMS

    out = Path(path)
    units = {t.name: t.unit for t in OBJECTIVE_TERMS}
    seed_colors = {"risk": "tab:purple", "radio": "tab:green", "energy": "tab:orange", "noise": "tab:brown"}
    halo = [pe.Stroke(linewidth=3.2, foreground="white"), pe.Normal()]
    M = len(result)
    sel = selected if selected is not None and 0 <= selected < M else None
    # hundreds of Pareto lines: the fainter the more there are, so seeds and selection stay readable
    alpha = float(np.clip(12.0 / max(M, 1), 0.05, 0.4))
    ex, ey, _top = maps.spec.extent

    # the top view fills the right column; its width follows the box's aspect ratio
    right = float(np.clip(1.5 * ex / ey, 0.6, 1.3))
    fig = plt.figure(figsize=(8.5 + 8.5 * right, 10), layout="constrained")
    gs = fig.add_gridspec(3, 2, width_ratios=[1.0, right], height_ratios=[1.0, 0.8, 0.3])
    ax_pc = fig.add_subplot(gs[0, 0])
    ax_prof = fig.add_subplot(gs[1, 0])
    ax_txt = fig.add_subplot(gs[2, 0])
    ax_top = fig.add_subplot(gs[:, 1])
    if title:
        fig.suptitle(title, fontsize=13)

    # --- parallel coordinates over the Pareto set (+ seeds), min-max per objective ---------------------
    allF = np.vstack([result.F, result.seed_F]) if not result.standard else result.F
    allF = allF[np.all(np.isfinite(allF), axis=1)]
    lo, hi = (allF.min(axis=0), allF.max(axis=0)) if len(allF) else (np.zeros(4), np.ones(4))
    span = np.where(hi > lo, hi - lo, 1.0)
    xs = np.arange(len(OBJECTIVES))
    for i in range(M):
        ax_pc.plot(xs, (result.F[i] - lo) / span, color="tab:blue" if result.feasible[i] else "tab:orange",
                   alpha=alpha, lw=0.8, zorder=1)
    if not result.standard:
        for s, f in zip(result.seeds, result.seed_F, strict=False):
            if np.all(np.isfinite(f)):
                ax_pc.plot(xs, (f - lo) / span, color=seed_colors.get(s.objective, "k"), ls="--", lw=1.8,
                           zorder=5, path_effects=halo, label=f"seed: best {s.objective}")
    if sel is not None:
        ax_pc.plot(xs, (result.F[sel] - lo) / span, color="crimson", lw=3, zorder=6, path_effects=halo,
                   label=f"selected #{sel}")
    ax_pc.plot([], [], color="tab:blue", lw=0.8, label=f"Pareto paths ({int(result.feasible.sum())} feasible)")
    if not result.feasible.all():
        ax_pc.plot([], [], color="tab:orange", lw=0.8, label="infeasible")
    ax_pc.set_xticks(xs, [f"{n} ({units.get(n, '')})\n{lo[i]:.4g} … {hi[i]:.4g}" for i, n in enumerate(OBJECTIVES)],
                     fontsize=8)
    ax_pc.set_xlim(-0.1, len(OBJECTIVES) - 0.9)
    ax_pc.set_ylabel("objective, 0 = best shown, 1 = worst")
    ax_pc.set_title(f"Pareto set: {M} paths ({int(result.feasible.sum())} feasible); axis ranges below")
    ax_pc.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8, frameon=False)

    # --- top view: buildings (grey by height), streets, water; paths; lat/lon on the opposite axes -----
    masks = underlay(maps.metadata)
    height = maps.height.data[:, :] if maps.height.data.ndim == 2 else maps.height.data[:, :, 0]
    hmax = max(float(height.max()), 1.0)
    ax_top.imshow(underlay_image(masks, height, vmax=hmax), origin="lower", extent=(0, ex, 0, ey),
                  interpolation="nearest")
    greys = LinearSegmentedColormap.from_list("roofs", [(0.82,) * 3, (0.20,) * 3])
    fig.colorbar(plt.cm.ScalarMappable(norm=Normalize(0, hmax), cmap=greys), ax=ax_top, shrink=0.6,
                 location="bottom", aspect=40, label="building height (m)")
    for i in range(M):
        ax_top.plot(result.points[i, :, 0], result.points[i, :, 1], color="tab:blue", alpha=alpha, lw=0.8)
    for s in result.seeds:
        ax_top.plot(s.nodes[:, 0], s.nodes[:, 1], ls="--", lw=1.6, color=seed_colors.get(s.objective, "k"),
                    path_effects=halo, label=f"seed: best {s.objective}")
    if sel is not None:
        p = result.points[sel]
        ax_top.plot(p[:, 0], p[:, 1], color="crimson", lw=2.5, path_effects=halo, label=f"selected #{sel}")
    ax_top.plot(*result.start[:2], "^", color="tab:green", mec="k", ms=11, label="start")
    ax_top.plot(*result.goal[:2], "v", color="tab:red", mec="k", ms=11, label="goal")
    handles, _ = ax_top.get_legend_handles_labels()
    if "streets" in masks:
        handles.append(mpatches.Patch(color=STREET_RGB, label="streets (motor traffic)"))
    if "water" in masks and masks["water"].any():
        handles.append(mpatches.Patch(color=WATER_RGB, label="water"))
    ax_top.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)
    ax_top.set_xlim(0, ex)
    ax_top.set_ylim(0, ey)
    ax_top.set_aspect("equal")
    ax_top.set_xlabel("x east of the box's south-west corner (m)")
    ax_top.set_ylabel("y north (m)")
    if maps.frame is not None:
        add_geodetic_axes(ax_top, maps.frame)
    ax_top.set_title("top view (© OpenStreetMap contributors)", fontsize=10)

    # --- altitude profiles over the share of each path's horizontal length ----------------------------
    # In metres every path would land at its own distance, and the vertical landings of hundreds of
    # paths drew a barcode; as a share of its own length each path takes off at 0 and lands at 1.
    def share(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))])
        return d / (d[-1] if d[-1] > 0 else 1.0), float(d[-1])

    for i in range(M):
        if i != sel:
            u, _ = share(result.points[i])
            ax_prof.plot(u, result.points[i, :, 2], color="tab:blue", alpha=alpha, lw=0.8)
    ax_prof.axhline(maps.min_flight_height, color="k", ls=":", lw=1, label="min flight height")
    if sel is not None:
        p = result.points[sel]
        u, length = share(p)
        ax_prof.fill_between(u, 0, maps.height.sample(p[:, :2]), color="0.55", step="mid",
                             label="buildings under the selection")
        ax_prof.plot(u, p[:, 2], color="crimson", lw=2.5, label=f"selected #{sel}")
        if length > 0:
            top_axis = ax_prof.secondary_xaxis("top", functions=(lambda f: np.multiply(f, length),
                                                                 lambda m: np.divide(m, length)))
            top_axis.set_xlabel("horizontal distance along the selection (m)", fontsize=8)
    ax_prof.plot([], [], color="tab:blue", lw=0.8, label="other Pareto paths")
    ax_prof.set_xlim(0, 1)
    ax_prof.set_ylim(bottom=0)
    ax_prof.set_xlabel("share of the path's horizontal length (0 = start, 1 = goal)")
    ax_prof.set_ylabel("height above ground (m)")
    ax_prof.legend(loc="upper right", fontsize=8, framealpha=0.85)

    # --- the run and the selection, in two columns ------------------------------------------------------
    ax_txt.axis("off")
    t = result.timings
    run = [f"algorithm {result.algorithm} ({'standard' if result.standard else 'hybrid'})",
           f"n_p = {result.n_control} control points",
           f"{result.evaluations} evaluations, {t.get('total', 0.0):.1f} s",
           f"niching: {result.niching.get('generations', 0)} niche generations"
           + (", still niched" if result.niching.get("still_niched") else ""),
           f"seeds {t.get('grid', 0) + t.get('seeds', 0):.1f} s, ANCP {t.get('ancp', 0):.1f} s, "
           f"evolution {t.get('evolution', 0):.1f} s"]
    chosen: list[str] = []
    if sel is not None:
        f, sm = result.F[sel], result.summary
        chosen = [f"selected #{sel} ({'feasible' if result.feasible[sel] else 'INFEASIBLE'})",
                  f"risk   {f[0]:.4g} {units.get('risk', '')}", f"radio  {f[1]:.4g} {units.get('radio', '')}",
                  f"energy {f[2]:.4g} J = {sm['energy_wh'][sel]:.2f} Wh", f"noise  {f[3]:.4g} {units.get('noise', '')}",
                  f"{sm['length_m'][sel]:.0f} m long, climb {sm['climb_m'][sel]:.0f} m, "
                  f"≈ {sm['flight_time_s'][sel] / 60:.1f} min"]
        if not result.feasible[sel]:
            chosen.append("violations G = " + ", ".join(f"{v:.3g}" for v in result.G[sel]))
    ax_txt.text(0.0, 1.0, "\n".join(run), va="top", family="monospace", fontsize=9, transform=ax_txt.transAxes)
    ax_txt.text(0.52, 1.0, "\n".join(chosen), va="top", family="monospace", fontsize=9,
                transform=ax_txt.transAxes)
    return save_figure(fig, out)



def plot_comparison(series: dict[str, NDArray[np.float64]], path: str | Path, *, title: str = "",
                    background: dict[str, Any] | None = None) -> Path:
    """Top view (planned vs flown over the map's buildings, streets and water when ``background`` is
    given, `ground_station.replay.map_underlay`) and height above home over flown distance, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"plot file {path}: the name must end in .png")
    planned, flown = series["planned"], series["flown"]
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1, 1.3]},
                                    layout="constrained")
    if background is not None:
        top.imshow(background["image"], origin="lower", extent=background["extent"], interpolation="nearest",
                   zorder=0)
    top.plot(planned[:, 0], planned[:, 1], "-o", color="tab:blue", ms=3, label="planned (mission)")
    if "curve" in series:
        top.plot(series["curve"][:, 0], series["curve"][:, 1], "--", color="tab:green", lw=1, label="planned curve")
    top.plot(flown[:, 0], flown[:, 1], "-", color="tab:red", lw=1, label="flown")
    xy = np.vstack([planned[:, :2], flown[:, :2]])
    pad = max(40.0, 0.1 * float(np.ptp(xy, axis=0).max()))
    (x0, y0), (x1, y1) = xy.min(axis=0) - pad, xy.max(axis=0) + pad
    half = max(x1 - x0, y1 - y0) / 2  # a square view around both tracks: the map shows the neighbourhood
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    top.set_xlim(cx - half, cx + half)
    top.set_ylim(cy - half, cy + half)
    top.set_aspect("equal")
    top.set_xlabel("east of home (m)")
    top.set_ylabel("north of home (m)")
    top.legend(loc="best", fontsize=8, framealpha=0.85)
    if background is not None:
        add_geodetic_axes(top, background["frame"], dx=background["dx"], dy=background["dy"])
        top.set_title("top view: buildings grey, streets orange, water blue (© OpenStreetMap contributors)",
                      fontsize=9)
    else:
        top.set_title("top view")
    planned_z = flown[:, 2] - series["alt_error"]
    side.plot(series["distance"], planned_z, "-", color="tab:blue", label="planned height")
    side.plot(series["distance"], flown[:, 2], "-", color="tab:red", lw=1, label="flown height")
    side.set_xlabel("flown distance (m)")
    side.set_ylabel("height above home (m)")
    side.legend(loc="best")
    side.set_title(f"max cross-track {series['cross_track'].max():.2f} m, "
                   f"max altitude error {np.abs(series['alt_error']).max():.2f} m")
    if title:
        fig.suptitle(title)
    save_figure(fig, path)
    return path


def plot_corridors(maps: MapSet, paths: Mapping[str, NDArray[np.floating]], path: str | Path, *,
                   title: str = "") -> Path:
    """``corridors.png``: the density of the selected paths (`corridor_density`) over the city's map
    (streets, water, buildings by height), with each pair's start and goal. Written atomically
    (``missionplanner batch``).

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.samples import block_maps
    >>> folder = tempfile.TemporaryDirectory()
    >>> maps = block_maps(folder.name)
    >>> line = np.array([[10.0, 10.0, 60.0], [200.0, 200.0, 60.0]])
    >>> plot_corridors(maps, {"a": line}, Path(folder.name) / "corridors.png").stat().st_size > 10_000
    True
    >>> folder.cleanup()
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from missionplanner.batch.summary import corridor_density

    lx, ly = (float(v) for v in maps.spec.extent[:2])
    extent = (0.0, lx, 0.0, ly)
    density = corridor_density(maps, list(paths.values()))
    fig, ax = plt.subplots(figsize=(9, 8), constrained_layout=True)
    ax.imshow(underlay_image(underlay(maps.metadata), maps.height.data), origin="lower", extent=extent,
              interpolation="nearest")
    if density.max() > 0:
        shown = np.ma.masked_equal(density, 0).T
        norm = LogNorm(vmin=1, vmax=max(2, int(density.max()))) if density.max() > 10 else None
        im = ax.imshow(shown, origin="lower", extent=extent, cmap="plasma", alpha=0.85, interpolation="nearest",
                       norm=norm, vmin=None if norm else 1, vmax=None if norm else max(1, int(density.max())))
        fig.colorbar(im, ax=ax, shrink=0.8, label="selected paths through the cell")
    for p in paths.values():
        p = np.asarray(p, dtype=float)
        if len(p):
            ax.plot(p[[0, -1], 0], p[[0, -1], 1], "o", ms=3, color="black", alpha=0.6)
    ax.set_xlim(0, lx)
    ax.set_ylim(0, ly)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    add_geodetic_axes(ax, maps.frame)
    ax.set_title(title or f"{len(paths)} selected paths of {maps.metadata.get('city', 'the city')} "
                 "(dots: starts and goals)   © OpenStreetMap contributors", fontsize=9)
    return save_figure(fig, path, dpi=110)
