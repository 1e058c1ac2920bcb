"""The models shipped in models/: each has its card, is what the card says, and runs on the simulated rig."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest

from dafoes_ros.cli import sim as sim_cli
from dafoes_ros.learning.evaluation.contact import CONTACT_MARGIN, NOISE_KEY
from dafoes_ros.learning.models import load_checkpoint
from dafoes_ros.learning.models.config import STATE_ONLY_MODELS
from dafoes_ros.learning.training.experiment import load_experiment
from dafoes_ros.replay import ReplayConfig, replay_bag
from dafoes_ros.sim.scene import scene_from_dict

MODELS_DIR = Path(__file__).parents[1] / 'models'
SHIPPED = sorted(MODELS_DIR.glob('*.pt'))
#: Three new sessions of the default scene (depth-targeted operator, 10 s, the benchmark's 160 x 120),
#: at seeds no benchmark clip used: one clip is too few to judge a model close to its training mean.
SESSION_SEEDS = (21, 22, 23)
#: The rig models' error on those sessions is at most this fraction of their training mean's.
RIG_FRACTION = 0.8



def test_models_are_shipped_small_with_a_card_that_names_their_hash() -> None:
    assert {p.stem for p in SHIPPED} >= {'fc-mixed', 'vit-mixed', 'rvit-mixed', 'fc-rig', 'rvit-rig'}
    for model in SHIPPED:
        assert model.stat().st_size < 2_000_000, f'{model.name}: more than a few MB'
        card = model.with_suffix('.md')
        assert card.exists(), f'{model.name} has no model card'
        text = card.read_text(encoding='utf-8')
        digest = hashlib.sha256(model.read_bytes()).hexdigest()
        assert re.search(rf'sha256[^\n]*{digest}', text), f'{card.name} does not name the file it describes'
        for section in ('## Data', '## Metrics', '## Known limits'):
            assert section in text, f'{card.name} lacks {section}'
        ckpt = load_checkpoint(model)
        assert f"`{ckpt['model_config']['name']}`" in text  # the card names the architecture


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp('rig')
    sessions = [{'operator': {'duration_s': 10.0}, 'camera': {'width': 160, 'height': 120}, 'seed': seed}
                for seed in SESSION_SEEDS]
    made = [sim_cli.simulate(scene_from_dict(session), 1, out / str(session['seed']), convert=False)
            for session in sessions]
    return [Path(clip.bag) for session in made for clip, _ in session]


@pytest.mark.parametrize('model', SHIPPED, ids=[p.stem for p in SHIPPED])
def test_a_shipped_model_estimates_live_on_the_simulated_rig(model: Path, bags: list[Path]) -> None:
    ckpt = load_checkpoint(model)
    training_mean = np.asarray(ckpt['normalization']['force_mean'])
    errors, mean_errors = [], []
    for bag in bags:
        result = replay_bag(bag, ReplayConfig(model))
        # the recurrent ones wait for their window
        assert len(result.estimates) >= 0.8 * result.inputs['state']
        assert np.all(np.isfinite(result.estimates)) and np.abs(result.estimates).max() < 20.0
        reference = np.stack([np.interp(result.stamps_ns, result.reference_stamps_ns, result.reference[:, k])
                              for k in range(3)], axis=1)
        assert np.abs(reference).max() > 1.0  # each session holds a press
        errors.append(result.estimates - reference)
        mean_errors.append(training_mean - reference)
    rmse = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
    mean_rmse = float(np.sqrt(np.mean(np.concatenate(mean_errors) ** 2)))
    # A broken pipeline (slots out of order, normalization lost) errs by several times this.
    assert rmse < 2.0 * mean_rmse, f"{model.name}: {rmse:.3f} N against its training mean's {mean_rmse:.3f} N"
    print(f'{model.name}: {rmse:.3f} N, its training mean {mean_rmse:.3f} N')
    if model.stem.endswith('-rig'):
        # Trained on the default scene for the haptic path: well below the training mean (the card).
        assert rmse < RIG_FRACTION * mean_rmse, f'{model.name}: {rmse:.3f} N, training mean {mean_rmse:.3f} N'
    if ckpt['model_config']['name'] not in STATE_ONLY_MODELS:
        # The image models see the surface the state cannot: they beat their training mean (the cards
        # say by how much). The state-only FC does not, on this rig (its card, Known limits).
        assert rmse < mean_rmse, f'{model.name}: {rmse:.3f} N, its training mean {mean_rmse:.3f} N'


@pytest.mark.parametrize('name', ['fc-rig', 'rvit-rig'])
def test_a_rig_model_was_trained_with_the_config_its_card_names(name: str) -> None:
    config = Path(__file__).parents[1] / 'config' / 'models' / f'{name}.yaml'
    assert f'config/models/{name}.yaml' in (MODELS_DIR / f'{name}.md').read_text(encoding='utf-8')
    experiment = load_experiment(config, {})
    ckpt = load_checkpoint(MODELS_DIR / f'{name}.pt')
    assert type(experiment.model).from_dict(ckpt['model_config']) == experiment.model
    assert type(experiment.train).from_dict(ckpt['train_config']) == experiment.train
    assert ckpt[NOISE_KEY]['margin_samples'] == CONTACT_MARGIN  # its dead band by today's definition
