"""The league (foosball_learning.league, issue 27): PFSP's probabilities and the moving win
rate by their formulas, snapshots joining the pool and the oldest leaving, per-table
opponents in VectorFoosballEnv, the config's refusals (bad values, a checkpoint of another
network), and a tiny run through `foosball train` (2 tables against SB and IB): its log's
pool columns, and a resume from a save point that ends as the uninterrupted run."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
import yaml
from conftest import REPO_ROOT

from foosball_agents.networks import NetworkConfig, load_checkpoint, save_checkpoint
from foosball_agents.reference import InterpolatedBlock, SimpleBlock
from foosball_bringup.cli import main
from foosball_core.config import ConfigError, load_config
from foosball_core.table import load_table
from foosball_learning import league
from foosball_learning.envs import EnvConfig, VectorFoosballEnv
from foosball_learning.league import (
    LeagueConfig,
    Member,
    Pool,
    moving_win_rate,
    pfsp_probabilities,
)
from foosball_learning.ppo import make_actor
from foosball_learning.training_run import TrainingRun

pytestmark = pytest.mark.usefixtures('one_torch_thread')

TABLE = load_table()
# 2 tables x 16 decisions x 4 frames = 128 frames an update, 6 updates; SB and IB only.
TINY = {
    'algorithm': 'league', 'seed': 3,
    'network': {'layers': [16], 'dueling': False, 'batch_norm': False,
                'action_mode': 'residual', 'intercepts': True},
    'critic_layers': [16], 'pool': ['sb', 'ib'],
    'snapshot_interval': 256, 'max_snapshots': 2,
    'num_envs': 2, 'action_repeat': 4, 'episode_seconds': 0.5,
    'total_steps': 768, 'rollout_steps': 16, 'update_epochs': 1, 'minibatches': 2,
    'eval_interval': 384, 'eval_games': 2, 'eval_seconds': 0.5, 'save_interval': 256,
}


def read_rows(path) -> list[dict[str, str]]:
    with open(path, newline='') as stream:
        return list(csv.DictReader(stream))


def write_config(tmp_path, **changes):
    path = tmp_path / 'league.yaml'
    path.write_text(yaml.safe_dump({**TINY, **changes}))
    return path


def config(**changes) -> LeagueConfig:
    return LeagueConfig.from_mapping({**TINY, **changes})


# --- the pool -----------------------------------------------------------------------------


def test_pfsp_favours_the_members_it_loses_to_by_the_formula():
    win_rates = [0.9, 0.5, 0.1, 1.0]
    power, floor = 2.0, 0.2
    probabilities = pfsp_probabilities(win_rates, power, floor)
    weights = np.array([0.1**2, 0.5**2, 0.9**2, 0.0])
    expected = (1 - floor) * weights / weights.sum() + floor / 4
    np.testing.assert_allclose(probabilities, expected)
    assert probabilities.sum() == pytest.approx(1.0)
    assert probabilities[2] > probabilities[1] > probabilities[0] > probabilities[3]
    assert probabilities[3] == pytest.approx(floor / 4)  # beaten always, still drawn
    # Power 0 is uniform; all beaten (every weight 0) too.
    np.testing.assert_allclose(pfsp_probabilities(win_rates, 0.0, 0.0), 0.25)
    np.testing.assert_allclose(pfsp_probabilities([1.0, 1.0], 2.0, 0.0), 0.5)


def test_moving_win_rate_is_a_mean_then_a_moving_average():
    rate = 0.25  # the mean of the first 4 games
    p = 0.5
    for games, score in enumerate([1.0, 0.0, 0.5, 1.0], start=1):
        p = moving_win_rate(p, games, score, rate)
    assert p == pytest.approx(np.mean([1.0, 0.0, 0.5, 1.0]))
    assert moving_win_rate(p, 5, 0.0, rate) == pytest.approx(p * (1 - rate))


def test_pool_records_outcomes_and_draws_towards_its_losses():
    pool = Pool.of_agents(['sb', 'ib'], config(pfsp_floor=0.0, win_rate_rate=0.5))
    assert pool.member('sb').win_rate == 0.5 and pool.member('ib').games == 0  # unplayed
    pool.record('sb', 'win')
    pool.record('ib', 'loss')
    pool.record('ib', 'draw')
    assert (pool.member('sb').win_rate, pool.member('sb').games) == (1.0, 1)
    assert pool.member('ib').win_rate == pytest.approx(0.25)
    pool.record('self_99', 'win')  # a member that left: ignored
    rng = np.random.default_rng(0)
    drawn = [pool.draw(rng).name for _ in range(200)]
    assert drawn.count('ib') == 200  # sb is always beaten: weight 0 without a floor
    pool.floor = 0.5
    drawn = [pool.draw(rng).name for _ in range(2000)]
    assert 0.2 < drawn.count('sb') / 2000 < 0.3  # the floor's 0.5 / 2


def test_snapshots_join_the_pool_and_the_oldest_leaves(tmp_path):
    pool = Pool.of_agents(['sb'], config())
    assert pool.add_snapshot(100, tmp_path / 'a.pt', max_snapshots=2) == []
    assert pool.add_snapshot(200, tmp_path / 'b.pt', max_snapshots=2) == []
    assert pool.names() == ['sb', 'self_100', 'self_200']
    snapshot = pool.member('self_200')
    assert snapshot.agent == 'dqn' and snapshot.params == {'checkpoint': str(tmp_path / 'b.pt')}
    assert snapshot.spec == f'dqn:checkpoint={tmp_path / "b.pt"}'
    assert pool.add_snapshot(300, tmp_path / 'c.pt', max_snapshots=2) == ['self_100']
    assert pool.names() == ['sb', 'self_200', 'self_300']
    restored = Pool.of_agents([], config())
    restored.restore(pool.state())
    assert restored.state() == pool.state()
    assert isinstance(restored.member('sb'), Member) and restored.member('sb').params is None


def test_vector_env_plays_each_table_against_the_chosen_opponent():
    envs = VectorFoosballEnv(2, EnvConfig(opponent='sb'), TABLE)
    asked = []

    def choose(index):
        asked.append(index)
        return ('ib', None) if index == 0 else ('sb', None)

    envs.choose_opponents(choose)
    envs.reset(seed=5)
    assert asked == [0, 1]
    assert isinstance(envs._matches[0].opponent, InterpolatedBlock)
    assert isinstance(envs._matches[1].opponent, SimpleBlock)
    envs.choose_opponents(None)
    envs.reset(seed=5)
    assert all(isinstance(match.opponent, SimpleBlock) for match in envs._matches)


# --- the config -----------------------------------------------------------------------------


@pytest.mark.parametrize(('changes', 'message'), [
    ({'snapshot_interval': -1}, 'snapshot_interval'),
    ({'eval_interval': -5}, 'eval_interval'),
    ({'save_interval': -1}, 'save_interval'),
    ({'pool': ['sb', 'zz']}, "unknown pool agents \\['zz'\\]"),
    ({'pool': ['sb', 'sb']}, 'twice'),
    ({'max_snapshots': 0}, 'max_snapshots'),
    ({'pfsp_floor': 1.5}, 'pfsp_floor'),
    ({'pfsp_power': -1.0}, 'pfsp_power'),
    ({'win_rate_rate': 0.0}, 'win_rate_rate'),
    ({'critic_warmup': -1}, 'critic_warmup'),
    ({'eval_seed': 899_999}, 'held-out'),
    ({'algorithm': 'ppo'}, 'algorithm'),
    ({'opponent': 'sb'}, 'opponent'),
])
def test_config_refuses_bad_values(changes, message):
    with pytest.raises(ConfigError, match=message):
        config(**changes)


def test_the_recipe_loads_and_its_initial_checkpoint_fits():
    recipe = LeagueConfig.from_mapping(load_config(REPO_ROOT / 'config' / 'train' / 'league.yaml'))
    assert recipe.pool == league.DEFAULT_POOL and recipe.num_envs == 16
    assert recipe.network.action_mode == 'residual' and recipe.snapshot_interval == 1_000_000
    actor = make_actor(recipe.network, TABLE)
    league.load_initial_actor(actor, recipe.init_checkpoint, recipe.network)
    networks, _ = load_checkpoint(REPO_ROOT / recipe.init_checkpoint)
    for ours, theirs in zip(actor.parameters(), networks.parameters(), strict=True):
        assert torch.equal(ours, theirs)


def test_a_checkpoint_of_another_network_is_refused(tmp_path, capsys):
    other = make_actor(NetworkConfig(layers=(8,), dueling=False, batch_norm=False,
                                     action_mode='residual', intercepts=True), TABLE)
    checkpoint = save_checkpoint(tmp_path / 'other.pt', other)
    path = write_config(tmp_path, init_checkpoint=str(checkpoint))
    with pytest.raises(SystemExit, match=r'network differs .* layers \(\[8\] in the '
                                         r'checkpoint, \[16\] here\)'):
        main(['train', str(path), '--run-dir', str(tmp_path / 'run'), '--no-progress'])
    with pytest.raises(SystemExit, match='does not exist'):
        main(['train', str(write_config(tmp_path, init_checkpoint=str(tmp_path / 'no.pt'))),
              '--run-dir', str(tmp_path / 'run2'), '--no-progress'])


# --- a tiny run -----------------------------------------------------------------------------


def without_wall_clock(rows, run_dir):
    return [{key: value.replace(str(run_dir.resolve()), 'RUN') for key, value in row.items()
             if key != 'wall_seconds'} for row in rows]


@pytest.mark.slow
def test_tiny_run_logs_the_pool_and_resumes_from_a_save_point_exactly(tmp_path, monkeypatch):
    path = write_config(tmp_path)
    whole, broken = tmp_path / 'whole', tmp_path / 'broken'
    assert main(['train', str(path), '--run-dir', str(whole), '--no-progress']) == 0
    rows = read_rows(whole / 'log.csv')
    assert [int(row['step']) for row in rows] == [128 * k for k in range(1, 7)]
    for column in ('sb_share', 'sb_moving_win_rate', 'ib_share', 'ib_moving_win_rate',
                   'snapshots_share', 'snapshots_moving_win_rate', 'pool_size',
                   'sb_win_rate', 'ib_win_rate'):
        assert column in rows[0]
    # Snapshots every 256 frames, at most two: the pool grows to 4 members and stays there.
    assert [int(row['pool_size']) for row in rows] == [2, 3, 3, 4, 4, 4]
    for row in rows:
        shares = float(row['sb_share']) + float(row['ib_share']) + float(row['snapshots_share'])
        assert shares == pytest.approx(1.0, abs=1e-5) or int(row['episodes']) == 0
        assert 0.0 <= float(row['sb_moving_win_rate']) <= 1.0
    members = {row['member'] for row in read_rows(whole / 'pool.csv') if row['step'] == '768'}
    assert members == {'sb', 'ib', 'self_512', 'self_768'}
    evaluated = read_rows(whole / 'evaluation.csv')
    assert {(row['step'], row['member']) for row in evaluated} == {
        ('384', 'sb'), ('384', 'ib'), ('384', 'self_256'),
        ('768', 'sb'), ('768', 'ib'), ('768', 'self_512'), ('768', 'self_768')}
    assert (whole / 'plots' / 'league.png').stat().st_size > 0
    final, metadata = load_checkpoint(whole / 'checkpoints' / 'final.pt')
    assert metadata['algorithm'] == 'league' and metadata['step'] == 768

    # The same run killed just after its state.pt at step 256, then resumed.
    original = TrainingRun.save_state

    def killed_after_saving(run):
        original(run)
        if run.progress.step == 256:
            raise RuntimeError('killed')

    monkeypatch.setattr(TrainingRun, 'save_state', killed_after_saving)
    with pytest.raises(RuntimeError, match='killed'):
        main(['train', str(path), '--run-dir', str(broken), '--no-progress'])
    monkeypatch.setattr(TrainingRun, 'save_state', original)
    assert len(read_rows(broken / 'log.csv')) == 2
    assert main(['train', str(path), '--run-dir', str(broken), '--resume',
                 '--no-progress']) == 0
    for name in ('log.csv', 'pool.csv', 'evaluation.csv'):
        assert (without_wall_clock(read_rows(broken / name), broken)
                == without_wall_clock(read_rows(whole / name), whole)), name
    resumed, _ = load_checkpoint(broken / 'checkpoints' / 'final.pt')
    for ours, theirs in zip(resumed.parameters(), final.parameters(), strict=True):
        assert torch.equal(ours, theirs)
    saved = torch.load(broken / 'state.pt', weights_only=True)
    assert [member['name'] for member in saved['pool']] == ['sb', 'ib', 'self_512', 'self_768']
