"""Model-based feed-forward of section 4.6 (eqs. 4.3 and 4.4, Fig. 4-9 / 4-10).

The reduced model (``clamp_plant.reduced.ReducedModel`` or any object with
``force(q_m, v_mps, a_mps2) -> N``) returns the generalized force F_q the crosshead needs in the
+q direction to follow (q, v, a). Eq. 4.3 (corrected) has the structure

    F_q(q, v, a) = m_act(q) a + c2(q) v^2 + c1(q) v + F0(q)

(inertia with m_act = m1 + n^2 m2, the n n' velocity term, viscous friction, a static part). As
the thesis stores n(x) and n'(x) in lookup tables, :class:`Feedforward` tabulates these four
coefficient functions once, at construction, on a position grid, from the model itself
(F0 = F(q,0,0), m_act = F(q,0,1) - F0, c1 = (F(q,1,0) - F(q,-1,0))/2,
c2 = (F(q,1,0) + F(q,-1,0))/2 - F0), checks that the model really has that structure, and
interpolates linearly. ``lookup=False`` calls the model every tick instead.

Sign (DESIGN.md "Sign conventions"): the cylinder force F_cyl pushes towards -q, its generalized
force on q is -F_cyl. To supply F_q we need F_cyl = -F_q, and with F_cyl = gain * u (thesis
actuator, Fig. 2-15):

    valve_ff = -F_q / gain(differential_on)        # eq. 4.4, gain 31300 / 14100 N/V
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clamp_plant.lookup import UniformTable, UniformTables

from clamp_controller.errors import FeedforwardError

# the one place where the cylinder's sign convention enters the controller (DESIGN.md)
VALVE_VOLTS_PER_Q_FORCE_SIGN = -1.0


@dataclass(frozen=True)
class FeedforwardTerms:
    """The terms of eq. 4.3 (generalized force on q, [N]) and the valve command of eq. 4.4 [V]."""

    inertia_n: float
    velocity_n: float
    friction_n: float
    static_n: float
    force_n: float
    valve_v: float


class Feedforward:
    """F_ff = model.force(q, v_ref, a_ref) (eq. 4.3) -> valve_ff = -F_ff / cylinder gain (eq. 4.4)."""

    def __init__(self, model, gain_n_per_v: float = 31300.0, gain_differential_n_per_v: float = 14100.0,
                 q_min_m: float = 0.0, q_max_m: float = 1.7, grid_step_m: float = 1e-3,
                 lookup: bool = True, structure_rtol: float = 1e-6):
        if not callable(getattr(model, 'force', None)):
            raise FeedforwardError('feed-forward model must have a method force(q_m, v_mps, a_mps2) -> N')
        for name, value in (('cylinder_gain_n_per_v', gain_n_per_v),
                            ('cylinder_gain_differential_n_per_v', gain_differential_n_per_v),
                            ('ff_grid_step_m', grid_step_m)):
            if not (math.isfinite(value) and value > 0.0):
                raise FeedforwardError(f'feed-forward {name!r} = {value!r} must be finite and > 0')
        if not q_max_m > q_min_m:
            raise FeedforwardError(f'feed-forward grid: q_max_m = {q_max_m} must exceed q_min_m = {q_min_m}')
        self.model = model
        self.gain_n_per_v = float(gain_n_per_v)
        self.gain_differential_n_per_v = float(gain_differential_n_per_v)
        self.lookup = bool(lookup)
        self._grid = None
        if self.lookup:
            n = int(math.ceil((q_max_m - q_min_m) / grid_step_m)) + 1
            self._grid = np.linspace(q_min_m, q_min_m + (n - 1) * grid_step_m, n)
            self._tabulate(structure_rtol)

    def _force(self, q, v, a) -> float:
        f = float(self.model.force(float(q), float(v), float(a)))
        if not math.isfinite(f):
            raise FeedforwardError(f'feed-forward model.force({q}, {v}, {a}) returned {f!r}')
        return f

    def _force_on_grid(self, v: float, a: float) -> np.ndarray:
        """model.force(q, v, a) on the whole grid: one vectorised call when the model takes an array of
        positions (ReducedModel: np.interp and elementwise arithmetic, the same values as point by point),
        else point by point."""
        q = self._grid
        try:
            f = np.asarray(self.model.force(q, v, a), dtype=float)
        except Exception:        # a scalar-only model: point by point below, which raises its real error
            f = None
        if f is None or f.shape != q.shape:
            return np.array([self._force(x, v, a) for x in q])
        bad = ~np.isfinite(f)
        if bad.any():
            i = int(np.argmax(bad))
            raise FeedforwardError(f'feed-forward model.force({q[i]}, {v}, {a}) returned {f[i]!r}')
        return f

    def _tabulate(self, rtol: float):
        q = self._grid
        f0, fa, fp, fm = (self._force_on_grid(v, a) for v, a in ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (-1.0, 0.0)))
        self._f0 = f0
        self._m_act = fa - f0
        self._c1 = 0.5 * (fp - fm)
        self._c2 = 0.5 * (fp + fm) - f0
        # scalar lookups for the 1 kHz path (same piecewise-linear values as np.interp on the grid)
        self._t_m_act, self._t_c2, self._t_c1, self._t_f0 = (UniformTable.on_grid(self._grid, c) for c in
                                                             (self._m_act, self._c2, self._c1, self._f0))
        self._t_all = UniformTables.on_grid(self._grid, (self._m_act, self._c2, self._c1, self._f0))   # the four at once
        # the lookup is only valid for models of the eq. 4.3 structure: check at other (v, a)
        scale = max(1.0, float(np.max(np.abs(self._m_act))) * 1.0)
        for x in q[:: max(1, len(q) // 7)]:
            for v, a in ((0.37, -2.1), (-1.3, 0.8), (0.05, 4.0)):
                direct = self._force(x, v, a)
                tab = self.terms(x, v, a, False).force_n
                if abs(direct - tab) > rtol * max(scale, abs(direct)):
                    raise FeedforwardError(
                        f'feed-forward lookup (ff_lookup=true) needs a model of the eq. 4.3 structure '
                        f'm(q) a + c2(q) v^2 + c1(q) v + F0(q); at q={x:.4f}, v={v}, a={a} the model gives '
                        f'{direct:.6g} N but the table {tab:.6g} N: set ff_lookup=false')

    def gain(self, differential_on: bool) -> float:
        """Expected cylinder gain [N/V] of eq. 4.4 (Table 2-2)."""
        return self.gain_differential_n_per_v if differential_on else self.gain_n_per_v

    def terms(self, q_m: float, v_ref_mps: float, a_ref_mps2: float, differential_on: bool) -> FeedforwardTerms:
        """The feed-forward terms at the measured position and the reference velocity / acceleration."""
        if self.lookup:
            inertia = self._t_m_act(q_m) * a_ref_mps2
            velocity = self._t_c2(q_m) * v_ref_mps * v_ref_mps
            friction = self._t_c1(q_m) * v_ref_mps
            static = self._t_f0(q_m)
            force = inertia + velocity + friction + static
        else:
            force = self._force(q_m, v_ref_mps, a_ref_mps2)
            inertia = velocity = friction = static = math.nan
        valve = VALVE_VOLTS_PER_Q_FORCE_SIGN * force / self.gain(differential_on)   # eq. 4.4
        return FeedforwardTerms(inertia, velocity, friction, static, force, valve)

    def valve_v(self, q_m: float, v_ref_mps: float, a_ref_mps2: float, differential_on: bool) -> float:
        """The valve command of :meth:`terms` (the same sums, without building the terms: the 1 kHz path)."""
        if not self.lookup:
            return self.terms(q_m, v_ref_mps, a_ref_mps2, differential_on).valve_v
        m_act, c2, c1, f0 = self._t_all(q_m)
        force = m_act * a_ref_mps2 + c2 * v_ref_mps * v_ref_mps + c1 * v_ref_mps + f0           # eq. 4.3
        return VALVE_VOLTS_PER_Q_FORCE_SIGN * force / self.gain(differential_on)              # eq. 4.4


class ClampLoadGrid:
    """The clamp load model's kinematics on its grid over the whole stroke, computed once, when the controller is
    built: the ClampLoadModel of a contact position q_c then takes the prefix up to q_c (the same values:
    np.arange's i-th element is start + i step whatever its stop, and the kinematics are elementwise). Building it
    in the tick that enters the clamping phase took 1.2-1.6 ms here, more than the 1 ms period (a real-time run's
    controller held up at die-kiss; benchmarks/late_tick_trace.py)."""

    def __init__(self, spec, grid_step_m: float = 2.5e-4):
        from clamp_plant.kinematics import Kinematics
        self.kinematics = Kinematics(spec.geometry)
        self.step_m = float(grid_step_m)
        full = np.arange(-0.015, spec.cylinder.stroke_m + grid_step_m, grid_step_m)
        self.lsp_position_m = self.kinematics.lsp_position(full)
        self.transformation_ratio = self.kinematics.transformation_ratio(full)


class ClampLoadModel:
    """Static clamp load on the crosshead after die-kiss (sections 2.4.3, 2.4.4), for the clamping phase.

    From the machine data only: the frame compliance chain (tie bars + toggle bars, K_lin) and the
    die-kiss crosshead position q_c (the mold height setting). Interference delta = x_lsp(q_c) -
    x_lsp(q), clamp force F = K_lin delta (the plant's default chain), generalized force on q
    G(q) = F j(q) (pushes +q). The cylinder force that balances it is F_cyl = G, so

        valve_clamp = G(q) / gain(differential_on)          (eq. 4.4 applied to the clamp load)

    Without it the velocity PID's integrator has to carry the load peak (~195 kN at q ~ 0.14 m)
    and cannot unwind fast enough when G falls towards the stretched toggle (negative stiffness
    ~1.4 MN/m): the crosshead snaps through the lock position.
    """

    def __init__(self, spec, contact_position_q_m: float, grid_step_m: float = 2.5e-4, grid=None):
        """``grid``: a ClampLoadGrid of the spec and step, computed beforehand (the controller's construction), so
        that entering the clamping phase takes only a prefix of it."""
        from clamp_plant.kinematics import Kinematics
        if not (math.isfinite(contact_position_q_m) and 0.0 < contact_position_q_m < spec.cylinder.stroke_m):
            raise FeedforwardError(f"clamp load model: 'clamp_contact_position_m' = {contact_position_q_m!r} "
                                   f'must lie in (0, {spec.cylinder.stroke_m}) m')
        kin = Kinematics(spec.geometry) if grid is None else grid.kinematics
        k_lin = spec.compliance.linear_stiffness_n_per_m
        self.contact_position_q_m = float(contact_position_q_m)
        x_c = kin.lsp_position(self.contact_position_q_m)
        self._grid = np.arange(-0.015, self.contact_position_q_m + grid_step_m, grid_step_m)
        if grid is None or grid.step_m != grid_step_m:
            x = kin.lsp_position(self._grid)                 # vectorised over the grid
            j = kin.transformation_ratio(self._grid)
        else:                                                # the same values: a prefix of the full-stroke grid
            n = len(self._grid)
            x, j = grid.lsp_position_m[:n], grid.transformation_ratio[:n]
        self._clamp_force = k_lin * np.maximum(x_c - x, 0.0)
        self._load = self._clamp_force * j
        self._t_clamp = UniformTable.on_grid(self._grid, self._clamp_force, right=0.0)
        self._t_load = UniformTable.on_grid(self._grid, self._load, right=0.0)

    def clamp_force_n(self, q_m: float) -> float:
        return self._t_clamp(q_m)

    def load_n(self, q_m: float) -> float:
        """G(q) [N], generalized force of the clamp on q (>= 0, pushes open)."""
        return self._t_load(q_m)
