"""The fitted model drives the plant and the controller's feed-forward (issue 5, must-show 4)."""
import numpy as np
import pytest

from clamp_analysis import candidates as cm
from clamp_analysis.residuals import prepare, rms
from clamp_controller.errors import FeedforwardError
from clamp_controller.feedforward import Feedforward
from clamp_plant.build import build_plant, die_kiss_position
from clamp_plant.model_file import FittedFeedforwardModel, load_fitted_model, save_fitted_model
from clamp_plant.reduced import InverseModel
from clamp_plant.spec import default_spec_path

from sim_helpers import SPEC, Q_START, make_measurement

MU, DM_CHD, DM_LSP, DIFF_SCALE = 0.07, 600.0, 3000.0, 1.3
PROV = {'recordings': ['<synthetic>'], 'command': 'test', 'date': '2024-01-01T00:00:00+00:00'}


def _entries(extra=()):
    """Model-file entries made by the analysis's own candidates (as run_validation writes them)."""
    out = []
    for c, th in ((cm.CoulombLsp(SPEC), [MU]), (cm.MassErrorCandidate(), [DM_CHD, DM_LSP]),
                  (cm.DifferentialGainCandidate(), [DIFF_SCALE])):
        e = c.to_effect(np.asarray(th), 0.0, SPEC)
        out.append({'name': c.name, 'category': c.category, 'channel': c.channel, 'class': e['class'],
                    'parameters': e['parameters'], 'fitted_parameters': c.params_dict(th),
                    'uncertainty': {n: 0.0 for n in c.param_names},
                    **{k: e[k] for k in ('weight_proportional',) if k in e}})
    return out + list(extra)


@pytest.fixture(scope='module')
def model_path(tmp_path_factory):
    return save_fitted_model(tmp_path_factory.mktemp('fm') / 'fitted_model.json', default_spec_path(),
                             _entries(), PROV)


def test_model_file_plant_reproduces_fitted_residual_reduction(model_path):
    """A recording of the plant built from the file: the thesis inverse model leaves a residual, the fitted
    candidates (same parameters) remove it; the file's LSP friction follows the plant's mold mass."""
    mold = 8000.0
    plant = build_plant({'fitted_model': str(model_path), 'mold_mass_kg': mold, 'initial_position_m': Q_START})
    coul = [e for e in plant.model.effects if e.category == 'coulomb_friction'][0]
    assert coul.force_n == pytest.approx(MU * (SPEC.bodies.lsp.mass_kg + mold) * SPEC.friction.g_mps2)
    prep = prepare(make_measurement('fm', mold_mass_kg=mold, v_fast=0.8, plant=plant), SPEC)
    before = rms(prep.residual_mechanics_n[prep.mask])
    eff = [(cm.CoulombLsp(SPEC), np.array([MU])), (cm.MassErrorCandidate(), np.array([DM_CHD, DM_LSP]))]
    after = rms((prep.force_n - cm.model_force(prep, SPEC, 'mechanics', eff))[prep.mask])
    # the floor: the same run of the thesis plant against the thesis model (quantisation, derivative error)
    thesis_plant = build_plant({'mold_mass_kg': mold, 'initial_position_m': Q_START})
    p0 = prepare(make_measurement('th', mold_mass_kg=mold, v_fast=0.8, plant=thesis_plant), SPEC)
    floor = rms(p0.residual_mechanics_n[p0.mask])
    assert before > 2.5 * floor
    # the file's parameters do as well as the best the candidates can do on this recording (their least-squares
    # fit): the plant the file builds is the candidates' model. (Not against the thesis plant's floor: with one
    # low-pass on force and motion the floor is the quantisation limit cycles of the velocity loop, whose
    # force the 12-bit position cannot resolve, and a heavier plant has others: 1.66 against 0.87 kN here.)
    best = cm.fit([prep], SPEC, 'mechanics', [(c, np.asarray(c.x0, float)) for c, _ in eff])
    best_rms = rms((prep.force_n - cm.model_force(prep, SPEC, 'mechanics', list(zip([c for c, _ in eff], best.thetas))))[prep.mask])
    assert after < 1.05 * best_rms
    assert after < 0.4 * before


def test_feedforward_model_matches_fitted_inverse_model(model_path):
    spec, effects, _ = load_fitted_model(model_path, mold_mass_kg=5000.0, actuator='thesis')
    ffm = FittedFeedforwardModel(spec, effects, 5000.0)
    inv = InverseModel(spec, 5000.0, effects=effects)
    rng = np.random.default_rng(1)
    q = rng.uniform(0.45, 1.6, 200)            # before die-kiss: no clamp contact
    v = rng.uniform(-1.3, 1.3, 200)
    a = rng.uniform(-8.0, 8.0, 200)
    np.testing.assert_allclose(ffm.cylinder_force(q, v, a), inv.cylinder_force(q, v, a), rtol=2e-3, atol=50.0)
    assert ffm.force(1.0, -0.5, 2.0) == pytest.approx(-float(inv.cylinder_force(np.array([1.0]), np.array([-0.5]),
                                                                               np.array([2.0]))[0]), rel=2e-3)
    assert ffm.cylinder_gain(True) == pytest.approx(DIFF_SCALE * spec.cylinder.gain_differential_n_per_v)
    assert ffm.mass(1.0) > InverseModel(spec, 5000.0).tables.at(1.0).mass_kg + DM_CHD
    with pytest.raises(FeedforwardError, match='ff_lookup=false'):       # dry friction: not eq. 4.3's form
        Feedforward(ffm, lookup=True)
    ff = Feedforward(ffm, lookup=False)
    assert ff.terms(1.0, -0.5, 2.0, False).force_n == pytest.approx(ffm.force(1.0, -0.5, 2.0))


def test_contact_and_hydraulic_parameters_reach_the_plant(tmp_path):
    extra = [{'name': 'contact_offset', 'class': None, 'category': 'clearance_backlash', 'channel': 'mechanics',
              'parameters': {'offset_m': 0.001}, 'uncertainty': {'offset_m': None},
              'spec_changes': {'contact_offset_m': 0.001}},
             {'name': 'spool_lag', 'class': None, 'category': 'actuator_lag', 'channel': 'actuator',
              'actuator': 'hydraulic', 'parameters': {'spool_time_constant_s': 0.02},
              'uncertainty': {'spool_time_constant_s': 0.001},
              'hydraulic_parameters': {'spool_time_constant_s': 0.02}}]
    p = save_fitted_model(tmp_path / 'm.json', default_spec_path(), _entries(extra), PROV)
    base = build_plant({})
    thesis = build_plant({'fitted_model': str(p)})
    assert thesis.model.contact.contact_position_m == pytest.approx(base.model.contact.contact_position_m - 0.001)
    assert die_kiss_position({'fitted_model': str(p)}) < die_kiss_position({})
    assert any(e.category == 'differential_circuit_gain' for e in thesis.model.effects)
    hyd = build_plant({'fitted_model': str(p), 'actuator': 'hydraulic'})
    assert hyd.model.actuator.params.spool_time_constant_s == pytest.approx(0.02)
    assert not any(e.category == 'differential_circuit_gain' for e in hyd.model.effects)   # thesis-actuator only


def test_must_show_4_fitted_ff_reduces_velocity_error(model_path):
    """Closing run, the fitted model as the machine, FF alone (velocity PID off in the closing segments):
    FF from the fitted model tracks better than FF from the thesis model."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / 'benchmarks' / 'fitted_model_control.py'
    spec_ = importlib.util.spec_from_file_location('fitted_model_control', path)
    mod = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(mod)
    thesis = mod.closing_run(model_path, 'thesis', 0.0, pid=False, max_duration_s=4.0)
    fitted = mod.closing_run(model_path, 'fitted', 0.0, pid=False, max_duration_s=4.0)
    assert fitted['rms_velocity_error_mps'] < 0.8 * thesis['rms_velocity_error_mps']
    assert fitted['limit_violations'] == 0
