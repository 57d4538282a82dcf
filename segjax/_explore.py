"""Live exploration in a notebook: sliders over the controls (or Λ, Pe) redrawing one heap.

A solve on the quick grid takes milliseconds once compiled, so the field c(x, z), the deposit
c(x, −1) and I_d can follow a slider. :func:`segjax.plotting.explore` returns an
:class:`Explorer`: with ipywidgets installed (``pip install segjax[notebooks]``) and a Jupyter
kernel running, it shows sliders and redraws on release; otherwise, or with ``static=True``,
it shows the figure of its current values. Either way :meth:`Explorer.set` changes values
from code, :meth:`Explorer.figure` returns the current matplotlib figure, and the rich
display carries a PNG beside the widget, so that a viewer without a widget front end (a
rendered notebook on a web page, nbconvert) still shows the heap.
"""

from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.figure import Figure

from ._drawing import field_mesh
from ._intensity import final_state
from ._kinematics import dimensionless, flow_rate_from_rise_velocity
from ._solve import solve

CONTROL_SLIDERS = {  # name → (label, unit shown, SI per shown unit, min, max, log scale)
    "d_s": ("d_s", "mm", 1e-3, 0.5, 4.0, False),
    "d_l": ("d_l", "mm", 1e-3, 0.5, 4.0, False),
    "v_r": ("v_r", "mm/s", 1e-3, 0.1, 100.0, True),
    "L": ("L", "m", 1.0, 0.1, 30.0, True),
}
"""Sliders of ``space="controls"``, over the validated range of the scaling laws."""

DIMENSIONLESS_SLIDERS = {
    "lam": ("Λ", "", 1.0, 1e-2, 1e2, True),
    "pe": ("Pe", "", 1.0, 1.0, 1e3, True),
}
"""Sliders of ``space="dimensionless"``."""


def in_kernel() -> bool:
    """Whether this runs in a Jupyter (IPython) kernel, where widgets can be shown."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and getattr(shell, "kernel", None) is not None


class Explorer:
    """One heap under live controls; made by :func:`segjax.plotting.explore`.

    Attributes:
        values: the current slider values, SI units (d_s, d_l in m, v_r in m/s, L in m; or
            Λ and Pe).
        solution: the :class:`segjax.Solution` (with its field) of the current values.
        lam, pe: the current Λ and Pe.
        widget: the ipywidgets box, or None in the static fallback.
    """

    def __init__(self, space, values, *, grid, alpha_deg, constants, static):
        self.space = space
        self.sliders = CONTROL_SLIDERS if space == "controls" else DIMENSIONLESS_SLIDERS
        self.values = _one_number_each(values)
        self.grid, self.alpha_deg, self.constants = grid, alpha_deg, constants
        self.error = None
        self._update()
        self.widget = None if static else self._build_widget()

    # -- the model --------------------------------------------------------------------------
    def _update(self):
        v = self.values
        if self.space == "controls":
            q = flow_rate_from_rise_velocity(v["v_r"], v["L"], self.alpha_deg)
            lam, pe = dimensionless(v["d_s"], v["d_l"], q, v["L"], self.constants)
        else:
            lam, pe = v["lam"], v["pe"]
        self.lam, self.pe = float(lam), float(pe)
        self.solution = solve(self.lam, self.pe, grid=self.grid, return_field=True, warn=False)

    @property
    def intensity(self) -> float:
        """I_d of the current deposit."""
        return float(self.solution.intensity)

    def set(self, **values):
        """Change values (SI units, the names of the sliders), solve and redraw.

        Raises:
            ValueError: an unknown name, or values outside what the model accepts (for
                example d_l < d_s); the previous values are kept.
        """
        unknown = sorted(set(values) - set(self.sliders))
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; the sliders are "
                             f"{list(self.sliders)}")
        previous = dict(self.values)
        self.values.update(_one_number_each(values))
        try:
            self._update()
        except ValueError:
            self.values = previous
            raise
        if self.widget is not None:
            self._sync_sliders()
            self._redraw()
        return self

    # -- drawing ----------------------------------------------------------------------------
    def figure(self) -> Figure:
        """The field c(x, z) and the deposit c(x, −1) of the current values."""
        s = self.solution
        fig = Figure(figsize=(7, 5), layout="constrained")
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
        mesh = top.pcolormesh(*field_mesh(s), vmin=0.0, vmax=1.0, cmap="coolwarm",
                              shading="gouraud")
        fig.colorbar(mesh, ax=top, label="$c_s$ (–)")
        top.set_ylabel(r"depth $z/\delta$ (–)")
        state = final_state(self.intensity)
        top.set_title(fr"$\Lambda$ = {self.lam:.3g}, Pe = {self.pe:.3g}: "
                      f"$I_d$ = {self.intensity:.3f} ({state})", fontsize="medium")
        bottom.plot(np.asarray(s.x), np.asarray(s.deposit), color="tab:red")
        bottom.set_ylim(0.0, 1.0)
        bottom.set_xlabel("streamwise position $x/L$ (–)")
        bottom.set_ylabel("deposit $c_s$ (–)")
        return fig

    def png(self) -> bytes:
        """The current figure as PNG bytes."""
        buffer = io.BytesIO()
        self.figure().savefig(buffer, format="png", dpi=90)
        return buffer.getvalue()

    def _repr_mimebundle_(self, include=None, exclude=None):
        bundle = {"text/plain": repr(self), "image/png": self.png()}
        if self.widget is not None:
            bundle.update(self.widget._repr_mimebundle_(include=include, exclude=exclude))
        return bundle

    def __repr__(self):
        shown = ", ".join(f"{k}={v:.4g}" for k, v in self.values.items())
        return (f"Explorer({shown}: Λ={self.lam:.4g}, Pe={self.pe:.4g}, "
                f"I_d={self.intensity:.4f})")

    # -- widgets ----------------------------------------------------------------------------
    def _build_widget(self):
        import ipywidgets as w

        self._controls = {}
        for name, (label, unit, scale, low, high, log) in self.sliders.items():
            value = self.values[name] / scale
            common = dict(description=f"{label} ({unit})" if unit else label,
                          continuous_update=False, readout_format=".3g",
                          style={"description_width": "initial"})
            if log:
                slider = w.FloatLogSlider(value=value, base=10, min=math.log10(low),
                                          max=math.log10(high), step=0.01, **common)
            else:
                slider = w.FloatSlider(value=value, min=low, max=high, step=0.05, **common)
            slider.observe(self._on_slider, names="value")
            self._controls[name] = slider
        self._image = w.Image(format="png")
        self._message = w.HTML()
        self._redraw()
        return w.VBox([w.HBox(list(self._controls.values())[:2]),
                       w.HBox(list(self._controls.values())[2:]), self._message, self._image])

    def _sync_sliders(self):
        for name, slider in self._controls.items():
            shown = self.values[name] / self.sliders[name][2]
            if not math.isclose(slider.value, shown, rel_tol=1e-9):
                slider.unobserve(self._on_slider, names="value")
                slider.value = shown
                slider.observe(self._on_slider, names="value")

    def _on_slider(self, change):
        name = next(n for n, s in self._controls.items() if s is change["owner"])
        try:
            self.set(**{name: change["new"] * self.sliders[name][2]})
            self.error = None
        except ValueError as error:
            self.error = str(error)
            self._redraw()

    def _redraw(self):
        self._message.value = "" if self.error is None else f"<b>not drawn:</b> {self.error}"
        self._image.value = self.png()


def _one_number_each(values) -> dict:
    """The explorer's values as floats; an array (an explorer shows one heap) or text is a
    ValueError naming the parameter (an array gave a JAX error from inside)."""
    out = {}
    for name, value in values.items():
        if isinstance(value, (str, bytes)) or np.ndim(value) != 0:
            raise ValueError(f"{name} must be one number (an explorer shows one heap; for "
                             f"many, segjax.solve or segjax.phase_map); got {value!r}")
        out[name] = float(value)
    return out
