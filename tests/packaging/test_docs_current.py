"""docs/topics.md and docs/parameters.md are what scripts/gen_docs.py makes of the tables today."""
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_generated_docs_are_current():
    gen = runpy.run_path(str(ROOT / 'scripts' / 'gen_docs.py'))
    for name, make in (('topics.md', gen['topics_md']), ('parameters.md', gen['params_md'])):
        assert (ROOT / 'docs' / name).read_text() == make(), \
            f'docs/{name} is stale: run .venv/bin/python scripts/gen_docs.py'
