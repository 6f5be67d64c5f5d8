"""Per-step completeness of the games in a bag, from the messages themselves (no rclpy).

sim_node publishes, for every step k of a game, /clock, the ball (/ball, or /ball/truth with
the synthetic camera), /rods/state and /game/state, all stamped with the sim time of step k;
/game/state carries k itself. In lockstep each team then answers with RodTargets whose `step`
is k, and the game takes step k+1 once both answered (or after sim_node's lockstep_timeout).

So a game is complete when:
- /game/state has every step from 0 to its last recorded one;
- every other state topic has a message stamped as each of those states;
- in lockstep, every team answered every step before the last (a state k+1 exists only after
  step k was answered, or timed out), or the bag records that the step timed out for it.

A lockstep timeout is in the bag when /diagnostics was recorded (the recorder's default):
sim_node publishes a DiagnosticArray at once on each timeout whose values name the step
(`last timeout step`) and the silent teams (`last timeout teams`). Those steps are excused for
those teams, and listed. Without /diagnostics in the bag, nothing records a timeout (sim_node
otherwise only logs a throttled warning): a step taken on a timeout is a missing answer, and
the check is strict.

A game reset (/game/reset) restarts the steps at 0: a step lower than the last one starts a new
game, as in foosball metrics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from foosball_core.messages import stamp_ns

GAME_TOPIC = '/game/state'
RODS_TOPIC = '/rods/state'
CLOCK_TOPIC = '/clock'
BALL_TOPICS = ('/ball/truth', '/ball')  # sim_node's ball: the truth when the camera is on
TARGET_TOPICS = {'/home/rod_targets': 'home', '/away/rod_targets': 'away'}
DIAGNOSTICS_TOPIC = '/diagnostics'
STEP_TOPICS = (GAME_TOPIC, RODS_TOPIC, CLOCK_TOPIC, *BALL_TOPICS, *TARGET_TOPICS,
               DIAGNOSTICS_TOPIC)
TIMEOUT_STEP_KEY = 'last timeout step'  # sim_node's diagnostics, sent at once on a timeout
TIMEOUT_TEAMS_KEY = 'last timeout teams'
TIMEOUTS_KEY = ' lockstep timeouts'  # '<team> lockstep timeouts': sim_node's counters
TIMEOUT_NOTE = ('no lockstep timeout is in the bag (/diagnostics not recorded): a step taken on '
                'a timeout counts as unanswered')
TIMEOUT_NOTE_RECORDED = ("sim_node's /diagnostics in the bag records no timeout for these "
                         'steps')
SHOWN_RANGES = 5


@dataclass
class StateRecord:
    """One recorded game state (the first message of its stamp)."""

    step: int
    stamp_ns: int
    bag_ns: int
    msg: object


@dataclass
class GameTrack:
    states: list[StateRecord] = field(default_factory=list)
    answers: dict[str, dict[int, int]] = field(
        default_factory=lambda: {team: {} for team in TARGET_TOPICS.values()})  # step: bag ns
    timeouts: dict[str, set[int]] = field(
        default_factory=lambda: {team: set() for team in TARGET_TOPICS.values()})


class StepCollector:
    """Fed with every decoded message of STEP_TOPICS in bag order; splits the games and keeps
    what the check needs."""

    def __init__(self) -> None:
        self._games: list[GameTrack] = []
        self.stamps: dict[str, set[int]] = {}
        self._seen: set[int] = set()
        self._answers: list[tuple[int, str, int]] = []  # (bag ns, team, step)
        self._timeouts: list[tuple[int, str, int]] = []  # (bag ns, team, step)
        self._assigned = (0, 0)
        self.timeouts_recorded = False  # sim_node's lockstep diagnostics are in the bag

    def add(self, topic: str, bag_ns: int, msg) -> None:
        if topic == GAME_TOPIC:
            stamp = stamp_ns(msg.header.stamp)
            if stamp in self._seen:
                return  # published again while waiting, or latched again
            self._seen.add(stamp)
            state = StateRecord(int(msg.step), stamp, bag_ns, msg)
            games = self._games
            if not games or (games[-1].states and state.step < games[-1].states[-1].step):
                games.append(GameTrack())
            games[-1].states.append(state)
        elif topic in TARGET_TOPICS:
            self._answers.append((bag_ns, TARGET_TOPICS[topic], int(msg.step)))
        elif topic == DIAGNOSTICS_TOPIC:
            self._add_diagnostics(bag_ns, msg)
        elif topic == CLOCK_TOPIC:
            self.stamps.setdefault(topic, set()).add(stamp_ns(msg.clock))
        elif topic in STEP_TOPICS:
            self.stamps.setdefault(topic, set()).add(stamp_ns(msg.header.stamp))

    def _add_diagnostics(self, bag_ns: int, msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if any(key.endswith(TIMEOUTS_KEY) for key in values):
                self.timeouts_recorded = True
            if TIMEOUT_STEP_KEY in values:
                try:
                    step = int(values[TIMEOUT_STEP_KEY])
                except ValueError:
                    continue
                for team in values.get(TIMEOUT_TEAMS_KEY, '').split():
                    if team in TARGET_TOPICS.values():
                        self._timeouts.append((bag_ns, team, step))

    @property
    def games(self) -> list[GameTrack]:
        """The games, each with the answers (and recorded timeouts) that belong to it: those
        of step k go to the game whose state k was recorded nearest in time to them. (Bag
        order is arrival order per topic, not across topics: the recorder may take an answer
        before the state it answers.)"""
        done_answers, done_timeouts = self._assigned
        if (done_answers, done_timeouts) != (len(self._answers), len(self._timeouts)):
            when = [{state.step: state.bag_ns for state in game.states} for game in self._games]
            for bag_ns, team, step in self._answers[done_answers:]:
                game = self._game_of(when, bag_ns, step)
                if game is not None:
                    game.answers[team].setdefault(step, bag_ns)
            for bag_ns, team, step in self._timeouts[done_timeouts:]:
                game = self._game_of(when, bag_ns, step)
                if game is not None:
                    game.timeouts[team].add(step)
            self._assigned = (len(self._answers), len(self._timeouts))
        return self._games

    def _game_of(self, when: list[dict[int, int]], bag_ns: int, step: int) -> GameTrack | None:
        candidates = [i for i, steps in enumerate(when) if step in steps]
        if candidates:
            return self._games[min(candidates, key=lambda i: abs(when[i][step] - bag_ns))]
        begun = [g for g in self._games if g.states and g.states[0].bag_ns <= bag_ns]
        if begun:  # its state was not recorded: the last game begun by then
            return begun[-1]
        return self._games[0] if self._games else None

    def ball_topic(self) -> str | None:
        return next((t for t in BALL_TOPICS if self.stamps.get(t)), None)


@dataclass
class GameSteps:
    """The per-step check of one game."""

    index: int  # 1-based, in bag order
    first_step: int
    last_step: int
    checked: list[str]  # topics checked, in order
    missing: dict[str, list[int]]  # topic: steps without its message (or answer)
    expected: dict[str, int]  # topic: how many steps it should have
    answers_checked: bool
    notes: list[str] = field(default_factory=list)
    timed_out: dict[str, list[int]] = field(default_factory=dict)  # topic: unanswered steps
    # that the bag records as lockstep timeouts (excused)

    @property
    def ok(self) -> bool:
        return not any(self.missing.values())

    def problems(self) -> list[str]:
        """One phrase per topic with missing steps, naming the first of them."""
        out = []
        for topic in self.checked:
            steps = self.missing.get(topic)
            if steps:
                what = 'answers' if topic in TARGET_TOPICS else 'steps'
                out.append(f'{topic} lacks {len(steps)} of {self.expected[topic]} {what}: '
                           f'{describe_steps(steps)}')
        return out

    def summary(self) -> str:
        span = f'steps {self.first_step}-{self.last_step}'
        if self.ok:
            what = ', '.join(self.checked)
            text = f'game {self.index} ({span}): every step on {what}'
        else:
            text = f'game {self.index} ({span}) is incomplete: ' + '; '.join(self.problems())
        return text + ''.join(f' ({note})' for note in self.notes)

    def as_dict(self) -> dict:
        return {'first_step': self.first_step, 'last_step': self.last_step,
                'checked': self.checked, 'answers_checked': self.answers_checked,
                'complete': self.ok, 'notes': self.notes,
                'missing': {t: describe_steps(s, limit=None) for t, s in self.missing.items()
                            if s},
                'missing_counts': {t: len(s) for t, s in self.missing.items()},
                'timed_out': {t: describe_steps(s, limit=None) for t, s in self.timed_out.items()
                              if s}}


def describe_steps(steps: list[int], limit: int | None = SHOWN_RANGES) -> str:
    """'0-119, 200, 305-307' (the first `limit` ranges, then how many more)."""
    ranges: list[list[int]] = []
    for step in sorted(steps):
        if ranges and step == ranges[-1][1] + 1:
            ranges[-1][1] = step
        else:
            ranges.append([step, step])
    shown = ranges if limit is None else ranges[:limit]
    text = ', '.join(f'{a}' if a == b else f'{a}-{b}' for a, b in shown)
    if len(shown) < len(ranges):
        text += f', ... ({len(ranges) - len(shown)} more ranges)'
    return text


def lockstep_mode(custom_data: dict[str, str], lockstep: bool | None) -> bool | None:
    """True/False as asked, else from the bag's custom_data `mode` (the launches store it);
    None when the bag does not say."""
    if lockstep is not None:
        return lockstep
    mode = custom_data.get('mode', '').strip().lower()
    return {'lockstep': True, 'realtime': False}.get(mode)


def check_games(collector: StepCollector, custom_data: dict[str, str],
                lockstep: bool | None = None) -> list[GameSteps]:
    """The per-step check of every game the collector saw."""
    mode = lockstep_mode(custom_data, lockstep)
    ball = collector.ball_topic()
    if mode is None:  # a bag of unknown origin: check the state topics it has
        state_topics = [t for t in (ball, RODS_TOPIC, CLOCK_TOPIC)
                        if t and collector.stamps.get(t)]
    else:  # sim_node's game: all of them
        state_topics = [ball or BALL_TOPICS[1], RODS_TOPIC, CLOCK_TOPIC]
    teams = [t.strip() for t in custom_data.get('active_teams', 'home,away').split(',')
             if t.strip()]
    target_topics = [topic for topic, team in TARGET_TOPICS.items() if team in teams]
    results = []
    for number, game in enumerate(collector.games, 1):
        steps = {state.step: state.stamp_ns for state in game.states}
        first, last = min(steps), max(steps)
        checked = [GAME_TOPIC, *state_topics]
        missing = {GAME_TOPIC: [k for k in range(last + 1) if k not in steps]}
        expected = {GAME_TOPIC: last + 1}
        notes = []
        for topic in state_topics:
            stamps = collector.stamps.get(topic, set())
            missing[topic] = [k for k, stamp in sorted(steps.items()) if stamp not in stamps]
            expected[topic] = len(steps)
            if not stamps:
                notes.append(f'{topic} is not in the bag')
        timed_out = {}
        if mode:
            for topic in target_topics:
                team = TARGET_TOPICS[topic]
                answered, excused = game.answers[team], game.timeouts[team]
                unanswered = [k for k in range(last) if k not in answered]
                missing[topic] = [k for k in unanswered if k not in excused]
                timed_out[topic] = [k for k in unanswered if k in excused]
                expected[topic] = last
                checked.append(topic)
                if timed_out[topic]:
                    notes.append(f'{topic}: {len(timed_out[topic])} steps taken on a lockstep '
                                 f'timeout (recorded on /diagnostics): '
                                 f'{describe_steps(timed_out[topic])}')
            if any(missing.get(t) for t in target_topics):
                notes.append(TIMEOUT_NOTE_RECORDED if collector.timeouts_recorded
                             else TIMEOUT_NOTE)
        elif mode is None:
            notes.append('answers not checked: the bag does not say the game was lockstep '
                         '(custom_data mode)')
        else:
            notes.append('realtime: answers are not per step, not checked')
        results.append(GameSteps(number, first, last, checked, missing, expected,
                                 answers_checked=bool(mode), notes=notes, timed_out=timed_out))
    return results
