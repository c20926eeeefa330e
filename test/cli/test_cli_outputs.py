"""Every output of every ``circumnav`` command: never lost, never left behind, never an input."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from circumnav_ros.cli import main
from bag_support import (
    ramp, read_replay_with_mcap, read_with_mcap, tree, write_bag, write_pose_bag)
from conftest import CONFIG, ROOT

PAPER = str(CONFIG / 'paper_sim.yaml')
KHEPERA = str(CONFIG / 'khepera_iv.yaml')
OLD = b'old content, must survive'
PNG = b'\x89PNG'
BAG, FILE = 'bag', 'file'


@pytest.fixture
def inputs(tmp_path):
    """Input bags in tmp_path/in: a Range ramp with commands, a replay output, poses."""
    src = tmp_path / 'in'
    src.mkdir()
    bag = write_bag(src / 'ramp', {'/range': ramp()},
                    commands=[(ns + 1000, 0.1, 0.2) for ns, _ in ramp()])
    assert main(['replay', str(bag), '--config', PAPER, '--out', str(src / 'replayed'),
                 '--json']) == 0
    read_replay_with_mcap(src / 'replayed', 50)
    poses = write_pose_bag(src / 'poses', [(1.0, k, 0.0) for k in range(10)])
    return {'ramp': bag, 'replayed': src / 'replayed', 'poses': poses}


# (command, output option, kind, other args); {ramp}, {replayed}, {poses}: input bags
CASES = [
    ('replay', '--out', BAG, ['{ramp}', '--config', PAPER]),
    ('replay', '--csv', FILE, ['{ramp}', '--config', PAPER, '--out', '{work}/o']),
    ('replay', '--plot', FILE, ['{ramp}', '--config', PAPER, '--out', '{work}/o']),
    ('mocap-range', '--out', BAG, ['{poses}', '--robot-topic', '/pose', '--target-xy', '0',
                                   '0']),
    ('plot', '--out', FILE, ['{replayed}']),
    ('sim', '--csv', FILE, ['--config', PAPER, '--duration', '1']),
    ('sim', '--plot', FILE, ['--config', PAPER, '--duration', '1']),
    ('preflight', '--plot', FILE, ['--config', KHEPERA, '--ranges', '1', '--headings', '2',
                                   '--duration', '1', '--modes', 'config', '--workers', '1']),
]
IDS = [f'{c[0]} {c[1]}' for c in CASES]


def command(case, inputs, work: Path, target: Path, *extra: str) -> list[str]:
    """Return the argv of ``case`` writing its output option to ``target``."""
    name, option, _, args = case
    names = {k: str(v) for k, v in inputs.items()}
    return [name, *(a.format(work=work, **names) for a in args), option, str(target), *extra]


def make_old(path: Path, kind: str) -> dict[str, bytes]:
    """Put an old output of ``kind`` at ``path``; return its tree."""
    if kind is BAG:
        path.mkdir()
        (path / 'metadata.yaml').write_bytes(OLD)
        (path / 'data.mcap').write_bytes(OLD)
    else:
        path.write_bytes(OLD)
    return tree(path)


def one_error_line(capsys, name: str) -> str:
    """Return the only stderr line, checked to be ``circumnav NAME: error: ...``."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f'circumnav {name}: error: '), err
    return err[0]


def listing(directory: Path) -> list[str]:
    """Return the names in ``directory``, hidden ones included."""
    return sorted(os.listdir(directory))


@pytest.mark.parametrize('case', CASES, ids=IDS)
def test_an_existing_output_is_refused_without_force(capsys, tmp_path, inputs, case):
    work = tmp_path / 'work'
    work.mkdir()
    target = work / 'target'
    before = make_old(target, case[2])
    assert main(command(case, inputs, work, target)) == 2
    line = one_error_line(capsys, case[0])
    assert f'{case[1]} {target}: exists already' in line and '--force' in line
    assert tree(target) == before
    assert listing(work) == ['target']


@pytest.mark.parametrize('case', CASES, ids=IDS)
def test_force_replaces_an_existing_output_whole(capsys, tmp_path, inputs, case):
    work = tmp_path / 'work'
    work.mkdir()
    target = work / 'target'
    make_old(target, case[2])
    assert main(command(case, inputs, work, target, '--force')) in (0, 1)
    capsys.readouterr()
    if case[2] is BAG:
        assert (target / 'metadata.yaml').read_bytes() != OLD
        assert not (target / 'data.mcap').exists()
        if case[0] == 'replay':
            read_replay_with_mcap(target, 50)
        else:
            read_with_mcap(target, {'/range': 10, '/robot_pose': 10},
                           {'/range': 'sensor_msgs/msg/Range',
                            '/robot_pose': 'geometry_msgs/msg/PoseStamped'})
    elif case[1] == '--csv':
        assert target.read_text().splitlines()[0].split(',')[0] in ('t', 'stamp')
    else:
        assert target.read_bytes()[:4] == PNG
    assert sorted(p.name for p in work.iterdir() if p.name != 'o') == ['target']
    assert [p for p in work.iterdir() if p.name.startswith('.')] == []


@pytest.mark.parametrize('case', CASES, ids=IDS)
@pytest.mark.parametrize('dangling', [False, True])
def test_a_symbolic_link_is_never_written_through(capsys, tmp_path, inputs, case, dangling):
    work = tmp_path / 'work'
    work.mkdir()
    real = tmp_path / 'real'
    if not dangling:
        make_old(real, case[2])
    before = tree(real) if real.exists() else None
    link = work / 'link'
    link.symlink_to(real)
    assert main(command(case, inputs, work, link, '--force')) == 2
    assert 'a symbolic link' in one_error_line(capsys, case[0])
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert (tree(real) if real.exists() else None) == before
    assert listing(work) == ['link']


@pytest.mark.parametrize('case', CASES, ids=IDS)
def test_an_output_over_the_config_or_inside_an_input_is_refused(capsys, tmp_path, inputs,
                                                                 case):
    work = tmp_path / 'work'
    work.mkdir()
    argv = command(case, inputs, work, work / 'x')
    if '--config' in argv:
        # the params file itself, spelled another way, and a hard link to it, with --force
        config = work / 'params.yaml'
        config.write_bytes(Path(argv[argv.index('--config') + 1]).read_bytes())
        os.link(config, work / 'hard.yaml')
        argv[argv.index('--config') + 1] = str(config)
        before = config.read_bytes()
        for spelling in (work / '..' / 'work' / 'params.yaml', work / 'hard.yaml'):
            assert main([*argv[:-1], str(spelling), '--force']) == 2
            line = one_error_line(capsys, case[0])
            assert f'is the --config {config}' in line and 'never overwritten' in line
        assert config.read_bytes() == before
        assert listing(work) == ['hard.yaml', 'params.yaml']
    if case[0] in ('replay', 'mocap-range', 'plot'):
        bag = Path(argv[1])
        before = tree(bag)
        assert main([*argv[:-1], str(bag / 'metadata.yaml'), '--force']) == 2
        assert 'inside the input bag' in one_error_line(capsys, case[0])
        assert main([*argv[:-1], str(bag), '--force']) == 2
        assert f'is the input bag {bag}' in one_error_line(capsys, case[0])
        assert tree(bag) == before


@pytest.mark.parametrize('first, second', [('--out', '--csv'), ('--out', '--plot'),
                                           ('--csv', '--plot')])
def test_two_outputs_of_one_replay_never_share_a_path(capsys, tmp_path, inputs, first,
                                                      second):
    # --csv equal to --out, spelled another way: refused before anything is written
    work = tmp_path / 'work'
    work.mkdir()
    paths = {'--out': work / 'o', '--csv': work / 'c.csv', '--plot': work / 'p.png'}
    paths[second] = work / '..' / 'work' / paths[first].name
    argv = ['replay', str(inputs['ramp']), '--config', PAPER]
    for option, path in paths.items():
        argv += [option, str(path)]
    assert main(argv) == 2
    line = one_error_line(capsys, 'replay')
    assert f'{first} {paths[first]} and {second} {paths[second]}: the same path' in line
    assert listing(work) == []


@pytest.mark.parametrize('second', ['--csv', '--plot'])
def test_an_output_inside_a_replaced_bag_is_refused(capsys, tmp_path, inputs, second):
    work = tmp_path / 'work'
    work.mkdir()
    before = make_old(work / 'o', BAG)
    assert main(['replay', str(inputs['ramp']), '--config', PAPER, '--out', str(work / 'o'),
                 second, str(work / 'o' / 'x'), '--force']) == 2
    assert 'one inside the other' in one_error_line(capsys, 'replay')
    assert listing(work) == ['o'] and tree(work / 'o') == before


def test_sim_csv_and_plot_never_share_a_path(capsys, tmp_path):
    path = tmp_path / 'same'
    assert main(['sim', '--config', PAPER, '--duration', '1', '--csv', str(path),
                 '--plot', str(tmp_path / '.' / 'same')]) == 2
    assert 'the same path' in one_error_line(capsys, 'sim')
    assert listing(tmp_path) == []


def test_an_output_holding_the_input_is_refused(capsys, tmp_path, inputs):
    # a file of a bag given as the input, the bag itself as --out --force
    bag = inputs['replayed']
    mcap = next(bag.glob('*.mcap'))
    before = tree(bag)
    assert main(['replay', str(mcap), '--config', PAPER, '--out', str(bag), '--force']) == 2
    assert f'holds the input bag {mcap}' in one_error_line(capsys, 'replay')
    assert tree(bag) == before


@pytest.mark.parametrize('kind, make', [
    (FILE, lambda p: p.mkdir()),
    (BAG, lambda p: p.write_bytes(OLD)),
    (BAG, lambda p: (p.mkdir(), (p / 'notes.txt').write_bytes(OLD))),
])
def test_force_replaces_only_the_same_kind(capsys, tmp_path, inputs, kind, make):
    target = tmp_path / 'target'
    make(target)
    before = tree(target)
    option = '--csv' if kind is FILE else '--out'
    argv = ['replay', str(inputs['ramp']), '--config', PAPER, '--out', str(tmp_path / 'o'),
            option, str(target), '--force']
    assert main(argv) == 2
    what = 'a regular file' if kind is FILE else 'a rosbag2 bag directory'
    assert f'exists and is not {what}' in one_error_line(capsys, 'replay')
    assert tree(target) == before and not (tmp_path / 'o').exists()


def test_a_failed_forced_run_leaves_the_old_outputs_whole(capsys, tmp_path, inputs):
    # --force, and the run fails halfway (a truncated message): the old outputs are intact
    from bag_support import range_raw, write_raw_bag
    raws = [(ns, range_raw(ns, r)) for ns, r in ramp(5000)]
    raws[4000] = (raws[4000][0], raws[4000][1][:10])
    bad = write_raw_bag(tmp_path / 'bad', '/range', 'sensor_msgs/msg/Range', raws)
    work = tmp_path / 'work'
    work.mkdir()
    old = {name: make_old(work / name, kind)
           for name, kind in (('o', BAG), ('c.csv', FILE), ('p.png', FILE))}
    assert main(['replay', str(bad), '--config', PAPER, '--out', str(work / 'o'),
                 '--csv', str(work / 'c.csv'), '--plot', str(work / 'p.png'), '--force']) == 2
    assert 'message too short' in one_error_line(capsys, 'replay')
    assert {name: tree(work / name) for name in old} == old
    assert listing(work) == sorted(old)


def test_a_missing_output_directory_is_one_line(capsys, tmp_path):
    assert main(['sim', '--config', PAPER, '--duration', '1', '--csv',
                 str(tmp_path / 'nope' / 'c.csv')]) == 2
    assert 'directory' in one_error_line(capsys, 'sim') and not (tmp_path / 'nope').exists()


# --- interrupts ------------------------------------------------------------------------

def _kill_self(signum):
    def hit(*args, **kwargs):
        os.kill(os.getpid(), signum)
        time.sleep(60)  # the handler raises at the next bytecode; a miss fails the test
    return hit


INTERRUPT_CASES = [
    ('replay', 'circumnav_ros.core.samples.Tally.add',
     ['{ramp}', '--config', PAPER, '--out', '{work}/o', '--csv', '{work}/c.csv',
      '--plot', '{work}/p.png']),
    ('mocap-range', 'circumnav_ros.bags.mocap.range_from_poses',
     ['{poses}', '--robot-topic', '/pose', '--target-xy', '0', '0', '--out', '{work}/o']),
    ('plot', 'circumnav_ros.figures.four_panels', ['{replayed}', '--out', '{work}/p.png']),
    ('sim', 'circumnav_ros.cli.sim.write_csv',
     ['--config', PAPER, '--duration', '1', '--csv', '{work}/c.csv', '--plot',
      '{work}/p.png']),
    ('preflight', 'circumnav_ros.figures.outcome_maps',
     ['--config', KHEPERA, '--ranges', '1', '--headings', '2', '--duration', '1',
      '--modes', 'config', '--workers', '1', '--plot', '{work}/p.png']),
]


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize('case', INTERRUPT_CASES, ids=[c[0] for c in INTERRUPT_CASES])
def test_an_interrupt_leaves_nothing_and_says_one_line(capsys, monkeypatch, tmp_path, inputs,
                                                       case, signum):
    name, where, args = case
    work = tmp_path / 'work'
    work.mkdir()
    monkeypatch.setattr(where, _kill_self(signum))
    previous = signal.getsignal(signum)
    names = {k: str(v) for k, v in inputs.items()}
    status = main([name, *(a.format(work=work, **names) for a in args)])
    assert status == 128 + signum
    assert capsys.readouterr().err.strip().splitlines() == [f'circumnav {name}: interrupted']
    assert listing(work) == []
    assert signal.getsignal(signum) is previous


# --- real processes: SIGINT, SIGTERM, SIGKILL halfway through a replay ------------------

CHILD = '''
import os, signal, sys
from pathlib import Path
from circumnav_ros.core import samples as replay
from circumnav_ros.cli import main
marker, after = Path(sys.argv[1]), int(sys.argv[2])
add = replay.Tally.add
def add_then_wait(self, result):
    add(self, result)
    if self.read == after:  # halfway: say so, then wait for the test's signal
        marker.write_text(str(os.getpid()))
        while True:
            signal.pause()
replay.Tally.add = add_then_wait
sys.exit(main(sys.argv[3:]))
'''


def start_halfway(tmp_path: Path, argv: list[str], after: int = 4100):
    """Start a replay in a process; return it once it is halfway (after ``after`` ranges)."""
    marker = tmp_path / 'halfway'
    proc = subprocess.Popen([sys.executable, '-c', CHILD, str(marker), str(after), *argv],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 120.0
    while not marker.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f'the replay did not get halfway (status {proc.returncode}): {err}')
        time.sleep(0.01)
    return proc


@pytest.fixture
def long_bag(tmp_path):
    """Write a 6000-range bag (three blocks of the replay's writer) into tmp_path/in."""
    (tmp_path / 'in').mkdir()
    return write_bag(tmp_path / 'in' / 'long', {'/range': ramp(6000, step=-1e-5)})


def replay_argv(bag: Path, work: Path, *extra: str) -> list[str]:
    """Return a replay's argv with every output in ``work``."""
    return ['replay', str(bag), '--config', PAPER, '--out', str(work / 'o'),
            '--csv', str(work / 'c.csv'), '--plot', str(work / 'p.png'), *extra]


def remnants(work: Path, pid: int) -> list[str]:
    """Return the temporary names of process ``pid`` in ``work``."""
    return sorted(n for n in os.listdir(work) if f'.circumnav-tmp-{pid}-' in n)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signalled_replay_process_leaves_only_its_input(tmp_path, long_bag, signum):
    work = tmp_path / 'work'
    work.mkdir()
    before = tree(long_bag)
    proc = start_halfway(tmp_path, replay_argv(long_bag, work))
    tmp = remnants(work, proc.pid)
    assert [n.split('.circumnav-tmp-')[0] for n in tmp] == ['.c.csv', '.o', '.p.png']
    bag = work / tmp[1] / 'o'
    assert (bag / 'o.mcap').exists() and not (bag / 'metadata.yaml').exists()  # half written
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum
    assert err.strip().splitlines() == ['circumnav replay: interrupted'] and out == ''
    assert listing(work) == []
    assert tree(long_bag) == before


def test_the_remnants_of_a_killed_replay_go_with_the_next_command(capsys, tmp_path,
                                                                  long_bag):
    work = tmp_path / 'work'
    work.mkdir()
    old = {name: make_old(work / name, kind)
           for name, kind in (('o', BAG), ('c.csv', FILE))}
    proc = start_halfway(tmp_path, replay_argv(long_bag, work, '--force'))
    pid = proc.pid
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=120)  # reaped: the pid is dead
    assert proc.returncode == -signal.SIGKILL
    left = remnants(work, pid)
    assert len(left) == 3 and any((work / n / 'c.csv').stat().st_size > 0 for n in left)
    assert {name: tree(work / name) for name in old} == old  # --force: the old are whole
    # what is not a remnant of a dead circumnav stays: a live process's, a file, others
    keep = [f'.x.circumnav-tmp-{os.getpid()}-abc', '.notes', f'.y.circumnav-tmp-{pid}-f']
    (work / keep[0]).mkdir()
    (work / keep[1]).mkdir()
    (work / keep[2]).write_bytes(OLD)
    assert main(['sim', '--config', PAPER, '--duration', '1', '--csv',
                 str(work / 's.csv')]) in (0, 1)
    capsys.readouterr()
    assert remnants(work, pid) == [keep[2]]
    assert listing(work) == sorted([*keep, 'c.csv', 'o', 's.csv'])
    assert {name: tree(work / name) for name in old} == old


# --- the rules, without a file system that can exchange --------------------------------

def test_force_without_renameat2_replaces_a_bag_and_a_file(capsys, monkeypatch, tmp_path,
                                                           inputs):
    from circumnav_ros.bags import outputs
    monkeypatch.setattr(outputs, '_RENAMEAT2', None)
    work = tmp_path / 'work'
    work.mkdir()
    make_old(work / 'o', BAG)
    make_old(work / 'c.csv', FILE)
    assert main(['replay', str(inputs['ramp']), '--config', PAPER, '--out', str(work / 'o'),
                 '--csv', str(work / 'c.csv'), '--force']) == 0
    capsys.readouterr()
    assert (work / 'c.csv').read_text().startswith('stamp')
    read_replay_with_mcap(work / 'o', 50)
    assert listing(work) == ['c.csv', 'o']


def test_an_old_output_set_aside_by_a_killed_process_is_put_back(tmp_path):
    from circumnav_ros.bags.outputs import remove_remnants
    dead = subprocess.run([sys.executable, '-c', 'import os; print(os.getpid())'],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    remnant = tmp_path / f'.o.circumnav-tmp-{pid}-abc123'
    remnant.mkdir()
    old = make_old(remnant / 'o.replaced', BAG)
    make_old(remnant / 'o', BAG)  # the new one, complete, not yet moved in
    assert remove_remnants(tmp_path) == [remnant]
    assert listing(tmp_path) == ['o'] and tree(tmp_path / 'o') == old


def test_outputs_move_in_together_or_not_at_all(tmp_path, monkeypatch):
    # the second output's path appears while the command runs: the first goes back out
    from circumnav_ros.bags import outputs
    from circumnav_ros.bags.outputs import Output, Outputs
    a, b = tmp_path / 'a', tmp_path / 'b'
    with pytest.raises(outputs.OutputError, match='exists already'):
        with Outputs([Output('--a', a), Output('--b', b)]) as staged:
            staged['--a'].write_bytes(b'new a')
            staged['--b'].write_bytes(b'new b')
            b.write_bytes(OLD)
    assert listing(tmp_path) == ['b'] and b.read_bytes() == OLD


def test_an_interrupt_while_outputs_move_in_takes_them_all_out(tmp_path, monkeypatch):
    from circumnav_ros.bags import outputs
    from circumnav_ros.bags.outputs import Output, Outputs
    a, b = tmp_path / 'a', tmp_path / 'b'
    a.write_bytes(OLD)
    move = outputs._move_new

    def move_then_signal(src, dst):
        move(src, dst)
        os.kill(os.getpid(), signal.SIGTERM)  # held until every output has moved
    monkeypatch.setattr(outputs, '_move_new', move_then_signal)
    from circumnav_ros.process.interrupts import Interrupted, INTERRUPTS
    with pytest.raises(Interrupted), INTERRUPTS:
        with Outputs([Output('--a', a), Output('--b', b)], force=True) as staged:
            staged['--a'].write_bytes(b'new a')
            staged['--b'].write_bytes(b'new b')
    assert listing(tmp_path) == ['a'] and a.read_bytes() == OLD
