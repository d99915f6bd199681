"""`clamp import`: a measurement (CSV + JSON sidecar) as a bag in the topic layout of our runs, so that
`clamp compare` and `clamp play` work between measurements and simulations."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .graph_result import bag_from_recording
from .loop import PERIOD_NS, Recording


def import_measurement(csv_path, out) -> dict:
    """Validate the measurement (clamp_analysis, exit 2 on any malformed row/column: nothing is written
    then) and write it as a bag at `out`."""
    from clamp_analysis.measurement import check_excitation, load_measurement, measurement_topics
    from clamp_io import topics
    meas = load_measurement(csv_path)                  # raises MeasurementError (a ValueError) naming row/column
    check_excitation(meas)                             # a silent valve under a travelling crosshead: refused
    layouts = {t.name: t.fields for t in topics.TOPICS}
    rec = Recording()
    for topic, columns in measurement_topics(meas).items():
        layout = layouts[topic]      # a measurement carries a prefix of it (the command without the controller's terms)
        fields = layout[:next((i for i, f in enumerate(layout) if f not in columns), len(layout))]
        data = np.column_stack([np.asarray(columns[f], dtype=float) for f in fields])
        for row in data:
            rec.add(topic, int(row[fields.index('tick')]) * PERIOD_NS, [float(x) for x in row])
    run_config = {'source': 'measurement', 'file': str(Path(csv_path).resolve()),
                  'recording_id': getattr(meas, 'recording_id', None),
                  'values': {'plant': measured_plant_values(meas)}}
    bag_from_recording(rec, out, run_config)
    return {'bag': str(out), 'samples': int(meas.n_samples)}


def measured_plant_values(meas) -> dict:
    """Plant node parameters for the measured machine's settings (the sidecar's mold mass and clamp setting,
    the hydraulic actuator when the measurement has chamber pressures, the first measured position), so that
    `clamp play` of a measurement bag drives a plant set up like the machine that was measured."""
    return {'actuator': 'thesis' if meas.p_a_pa is None else 'hydraulic',
            'mold_mass_kg': float(meas.mold_mass_kg), 'clamp_percent': float(meas.clamp_percent),
            'initial_position_m': float(meas.crosshead_position_m[0])}
