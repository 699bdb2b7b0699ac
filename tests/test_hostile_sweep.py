"""Hostile input to sweeps: a scheduler address that is not a Dask scheduler, specs too large to expand,
SIGTERM to a sweep on a process pool, and hand-edited journal rows.

Every case has a hang guard (conftest's ``HANG_LIMIT_S``, minutes); what a case may cost is bounded by
counts (cases expanded, draws), not by seconds of wall time.
"""

from __future__ import annotations

import http.server
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import HANG_LIMIT_S

from mm_pin import sweep
from mm_pin.errors import InputError

#: Three short measured-force cases (a fraction of a second each).
SMALL = {"base": {"duration": 0.4, "window": [0.1, 0.2]}, "grid": {"kp": [16.0, 25.0, 36.0]}}


pytestmark = pytest.mark.usefixtures("hang_guard")  # every test fails past HANG_LIMIT_S (a hang)


def _run_cli(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mm_pin", *args], capture_output=True, text=True,
                          timeout=HANG_LIMIT_S, **kwargs)


# ------------------------------------------------------------------------------------------ scheduler
@pytest.fixture
def http_server():
    """A plain HTTP server on a free local port (it accepts connections and speaks HTTP, not Dask)."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_a_scheduler_address_that_is_not_a_dask_scheduler_fails_within_the_timeout(tmp_path, http_server):
    """An address where an HTTP server accepts the connection used to hang forever despite the connect
    timeout; it is a SchedulerError saying that something answers there but not as a Dask scheduler."""
    pytest.importorskip("dask.distributed")
    with pytest.raises(sweep.SchedulerError) as info:
        sweep.run_sweep(SMALL, tmp_path, scheduler=http_server, progress=False, connect_timeout=2.0)
    message = str(info.value)
    assert http_server.split("//")[1] in message and "not answer as a Dask scheduler" in message
    assert "within 2 s" in message
    assert not (tmp_path / sweep.TABLE_NAME).exists()


def test_cli_scheduler_that_is_an_http_server_exits_2_in_one_line(tmp_path, http_server):
    """``mm-pin sweep --scheduler`` of an HTTP server exits 2 with one line, no traceback, no hang."""
    pytest.importorskip("dask.distributed")
    spec = tmp_path / "spec.toml"
    spec.write_text("[base]\nduration = 0.4\n[grid]\nkp = [16.0]\n")
    proc = _run_cli("sweep", str(spec), "--out", str(tmp_path / "out"), "--scheduler", http_server,
                    "--connect-timeout", "2", "--quiet")
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line.startswith("mm-pin")]
    assert "Traceback" not in proc.stderr and len(lines) == 1
    assert lines[0].startswith("mm-pin: error: ") and "not answer as a Dask scheduler" in lines[0]


def test_a_dask_worker_address_is_not_taken_for_the_scheduler(tmp_path):
    """A worker's address (a Dask server, but not the scheduler) is a SchedulerError saying which it is."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        worker = next(iter(cluster.workers.values())).worker_address
        with pytest.raises(sweep.SchedulerError, match="is a Dask Worker, not a scheduler"):
            sweep.run_sweep(SMALL, tmp_path, scheduler=worker, progress=False, connect_timeout=HANG_LIMIT_S)


# ------------------------------------------------------------------------------------------ case limit
class _NoExpansion:
    """Stands for the expanders: counts calls and fails the test if a block is expanded or drawn."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        raise AssertionError("a block was expanded before the case limit was checked")


@pytest.mark.parametrize(("spec", "count"), [
    pytest.param({"grid": {"kp": list(range(1, 1001)), "kv": list(range(1, 1001)),
                           "duration": list(range(1, 1001))}}, "1e+09", id="grid-1000-cubed"),
    pytest.param({"random": {"n": 1e9, "kp": [10.0, 50.0]}}, "1e+09", id="random-n-1e9-float"),
    pytest.param({"random": {"n": 10**9, "kp": [10.0, 50.0]}}, "1e+09", id="random-n-1e9-integer"),
    pytest.param({"grids": [{"kp": list(range(1, 801)), "kv": list(range(1, 801))},
                            {"kp": list(range(1, 801)), "kv": list(range(1, 801))}]}, "1.28e+06",
                 id="two-grids-together"),
    pytest.param({"grid": {"kp": list(range(1, 1001)), "kv": list(range(1, 1001))},
                  "random": {"n": 1, "kp": [10.0, 50.0]}}, "1e+06", id="grid-then-random"),
])
def test_too_many_cases_are_refused_before_anything_is_expanded(spec, count, monkeypatch, tmp_path):
    """A spec of more than MAX_CASES cases (one block or several together) is refused by counting: no
    grid is expanded and nothing is drawn (a 1000 x 1000 x 1000 grid used to fill gigabytes first)."""
    no_grid, no_draw = _NoExpansion(), _NoExpansion()
    monkeypatch.setattr(sweep, "_expand_grid", no_grid)
    monkeypatch.setattr(sweep, "_expand_random", no_draw)
    with pytest.raises(InputError) as info:
        sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    assert f"{count} cases, more than MAX_CASES = {sweep.MAX_CASES}" in str(info.value)
    assert no_grid.calls == no_draw.calls == 0
    assert not (tmp_path / sweep.JOURNAL_NAME).exists()


def test_the_case_limit_itself_is_counted_exactly():
    """MAX_CASES cases are not more than MAX_CASES: the count is the product, compared with '>'."""
    side = int(round(sweep.MAX_CASES ** 0.5))
    assert side * side == sweep.MAX_CASES
    where = "spec"
    assert sweep._grid_size({"kp": list(range(side)), "kv": list(range(side)), "name": "g"}, where) == sweep.MAX_CASES
    assert sweep._random_size({"n": 7, "kp": [1, 2]}, where) == 7
    with pytest.raises(InputError, match="n .the number of cases. must be an integer >= 1, got 2.5"):
        sweep._random_size({"n": 2.5}, where)


def test_a_toml_nesting_bomb_is_one_input_error(tmp_path):
    """Arrays nested 100,000 deep used to end in a RecursionError traceback; the spec is refused in one line."""
    bomb = tmp_path / "bomb.toml"
    bomb.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(InputError, match="bomb.toml"):
        sweep.load_spec(bomb)


# ------------------------------------------------------------------------------------------ SIGTERM
def _proc_files(name: str) -> Iterator[tuple[int, bytes]]:
    """``(pid, content)`` of ``/proc/PID/name`` for every process whose file can be read."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            yield int(entry), Path(f"/proc/{entry}/{name}").read_bytes()
        except OSError:
            continue


def _descendants(pid: int) -> set[int]:
    """The live descendants of ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry, raw in _proc_files("stat"):
        stat = raw.decode(errors="replace")
        fields = stat[stat.rfind(")") + 2:].split()
        if fields[0] != "Z":
            children.setdefault(int(fields[1]), []).append(entry)
    out: set[int] = set()
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in out:
                out.add(child)
                todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2:].split()[0] != "Z"


def _sigterm_sweep(spec: Path, out: Path, ready: Callable[[int], bool], poll: float,
                   env: dict[str, str] | None = None) -> tuple[int, str]:
    """Start ``mm-pin sweep SPEC --workers 2 --out OUT``, wait for its first line (printed just before the pool
    is made), poll every ``poll`` seconds until ``ready(pid)``, send SIGTERM; its exit code and stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "mm_pin", "sweep", str(spec), "--workers", "2", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        started = proc.stderr.readline()  # "sweep: 4 cases; 4 to run on 2 local processes", then the pool starts
        assert "to run on 2 local processes" in started, started
        while not ready(proc.pid):
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(poll)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=HANG_LIMIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process tree from /proc")
def test_sigterm_stops_a_pool_sweep_and_leaves_no_process_behind(tmp_path):
    """SIGTERM (what timeout, Slurm, systemd and docker stop send) to ``mm-pin sweep --workers 2`` stops it as
    Ctrl-C does: the journal is kept, the message says where it stopped, the exit code is 128 + 15, and no
    pool worker, forkserver or resource tracker is left running; the same command then resumes."""
    spec = tmp_path / "spec.toml"
    spec.write_text("[base]\nduration = 2.0\ncontrol_rate = 1000.0\n[grid]\nkp = [16.0, 25.0, 36.0, 49.0]\n")
    # (cases of seconds each: some are running when the signal comes)
    out = tmp_path / "out"
    seen: set[int] = set()

    def up(pid: int) -> bool:  # the forkserver and the two workers (and the resource tracker) are up
        seen.update(_descendants(pid))
        return len(seen) >= 3

    returncode, err = _sigterm_sweep(spec, out, up, 0.05)
    assert returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    assert "terminated" in err and "journal.jsonl" in err and "resume" in err
    while any(_alive(pid) for pid in seen):  # orphans would stay: the hang guard fails the test then
        time.sleep(0.1)
    header = json.loads((out / sweep.JOURNAL_NAME).read_text().splitlines()[0])
    assert header["cases"] == 4
    resumed = _run_cli("sweep", str(spec), "--workers", "1", "--out", str(out), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert len(sweep.read_table(out / sweep.TABLE_NAME)) == 4


def _marked(mark: str) -> set[int]:
    """The live processes whose environment holds ``MM_PIN_TEST_MARK=mark`` (a sweep's and everything it
    started, wherever they were reparented)."""
    return {pid for pid, environ in _proc_files("environ")
            if f"MM_PIN_TEST_MARK={mark}".encode() in environ.split(b"\0") and _alive(pid)}


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="reads the processes' environments from /proc")
def test_sigterm_while_the_pool_starts_its_workers_stops_the_sweep_cleanly(tmp_path):
    """SIGTERM that comes while the pool is still starting its workers (before any case runs) stops the sweep
    as one that comes later does: exit code 143, its message, no traceback (a worker forked but not yet known
    to the pool used to fail to open the pool's semaphores once the sweep had exited, and the pool's thread to
    fail on a case cancelled under it), no process of the sweep left running; the same command then resumes."""
    spec = tmp_path / "spec.toml"
    spec.write_text("[base]\nduration = 2.0\ncontrol_rate = 1000.0\n[grid]\nkp = [16.0, 25.0, 36.0, 49.0]\n")
    out = tmp_path / "out"
    mark = f"{os.getpid()}-{tmp_path.name}"
    # the resource tracker and the forkserver, which takes seconds to import the package before it forks a worker
    returncode, err = _sigterm_sweep(spec, out, lambda pid: len(_descendants(pid)) >= 2, 0.01,
                                     env={**os.environ, "MM_PIN_TEST_MARK": mark})
    assert returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and "Error" not in err, err
    assert "terminated (SIGTERM) after 0 of 4 cases" in err
    for _ in range(int(HANG_LIMIT_S / 0.1)):  # a worker stopped late may take a moment to go
        if not _marked(mark):
            break
        time.sleep(0.1)
    assert not _marked(mark)
    resumed = _run_cli("sweep", str(spec), "--workers", "1", "--out", str(out), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert len(sweep.read_table(out / sweep.TABLE_NAME)) == 4


def test_a_signal_held_back_while_workers_start_reaches_its_handler_after():
    """Ctrl-C or SIGTERM that comes while a pool starts its workers is held back and delivered, once, to the
    handler that was in place as soon as the block ends; the handlers are then as they were."""
    import threading

    from mm_pin.sweep import _signals_held

    seen: list[int] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # (a test runner may ignore Ctrl-C)
    try:
        with _signals_held():
            signal.raise_signal(signal.SIGTERM)  # delivered in this thread, at once
            for _ in range(100):  # a handler runs between bytecodes: give it chances to (wrongly) run here
                sum(range(10))
            assert seen == []
        assert seen == [signal.SIGTERM]
        with pytest.raises(KeyboardInterrupt):
            with _signals_held():
                signal.raise_signal(signal.SIGINT)
                assert seen == [signal.SIGTERM]
        with _signals_held():
            pass
        assert seen == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        outside: list[BaseException] = []

        def in_a_thread() -> None:  # signal.signal may not be called there: the block runs as it is
            try:
                with _signals_held():
                    pass
            except BaseException as exc:  # noqa: BLE001
                outside.append(exc)

        thread = threading.Thread(target=in_a_thread)
        thread.start()
        thread.join()
        assert outside == []
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process tree from /proc")
@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_sweep_outside_the_main_thread_leaves_no_process_behind(tmp_path, how):
    """A program whose sweep runs in another thread cannot handle SIGTERM there (Python runs handlers in the
    main thread), and nothing handles SIGKILL: the process dies at once. Its pool workers end with it (they
    watch it), and so do the forkserver and the resource tracker; without that they stayed, asleep for good."""
    script = tmp_path / "threaded.py"
    out = tmp_path / "out"
    script.write_text(
        "import threading\n"
        "from mm_pin import sweep\n"
        "spec = {'base': {'duration': 6.0, 'control_rate': 1000.0}, 'grid': {'kp': [16.0, 25.0, 36.0, 49.0]}}\n"
        "if __name__ == '__main__':\n"
        f"    t = threading.Thread(target=sweep.run_sweep, args=(spec, {str(out)!r}),\n"
        "                         kwargs={'workers': 2, 'progress': False})\n"
        "    t.start()\n"
        "    t.join()\n")
    env = {**os.environ, "MM_PIN_BACKEND": "reference"}  # cases of seconds: some are running when the signal comes
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        seen: set[int] = set()
        while len(seen) < 4:  # the resource tracker, the forkserver and the two workers are up
            assert proc.poll() is None, proc.stderr.read()
            seen |= _descendants(proc.pid)
            time.sleep(0.05)
        proc.send_signal(how)
        proc.communicate(timeout=HANG_LIMIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -how
    while any(_alive(pid) for pid in seen):  # orphans would stay: the hang guard fails the test then
        time.sleep(0.1)
    assert (out / sweep.JOURNAL_NAME).exists()


# ------------------------------------------------------------------------------------------ journal
def _edit(journal: Path, line: int, change) -> None:
    """Apply ``change`` to the row on 1-based ``line`` of the journal (the header is line 1)."""
    lines = journal.read_text().splitlines()
    row = json.loads(lines[line - 1])
    change(row)
    lines[line - 1] = json.dumps(row)
    journal.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(("change", "reason"), [
    pytest.param(lambda row: row.update(decoupling_residual="small"), "column 'decoupling_residual'",
                 id="wrong-type-result"),
    pytest.param(lambda row: row.update(kp=99.0), "column 'kp' is 99.0", id="parameter-not-the-spec's"),
    pytest.param(lambda row: row.update(case=99), "case 99 is not a case of this spec", id="case-not-in-spec"),
    pytest.param(lambda row: row.update(extra=1), "column 'extra'", id="extra-column"),
    pytest.param(lambda row: row.pop("status"), "lacks the column 'status'", id="missing-column"),
    pytest.param(lambda row: row.update(status="done"), "status 'done'", id="unknown-status"),
    pytest.param(lambda row: row.update(case="1"), "column 'case'", id="case-as-text"),
    pytest.param(lambda row: row.update(stop_time=True), "column 'stop_time'", id="bool-for-a-number"),
    pytest.param(lambda row: row.update(decoupling_residual=row["decoupling_residual"] * 0.5),
                 "its checksum does not match its values", id="a-value-edited-of-its-type"),
    pytest.param(lambda row: row.update(status="singular"), "its checksum does not match", id="another-status"),
    pytest.param(lambda row: row.pop("checksum"), "it has no checksum", id="checksum-dropped"),
    # the checksum covers the spec's hash: a row that fits this spec but was signed for another (carried over
    # from another sweep's journal) is refused too
    pytest.param(lambda row: row.update(checksum=sweep._row_checksum({k: v for k, v in row.items() if k != "checksum"},
                                                                      "0" * 20)),
                 "its checksum does not match", id="signed-for-another-spec"),
])
def test_hand_edited_journal_rows_are_ignored_with_their_line(tmp_path, monkeypatch, caplog, change, reason):
    """A journal row edited by hand (a wrong type, a parameter the spec's case does not have, a case the spec
    lacks, a column too many or too few, a status no run gives, a value changed within its type, its checksum
    dropped or made for another spec) is not taken as a result: resuming says
    which line it ignored and why, runs that case again, and the table equals a fresh sweep's."""
    sweep.run_sweep(SMALL, tmp_path, workers=1, progress=False)
    journal = tmp_path / sweep.JOURNAL_NAME
    _edit(journal, 3, change)  # the row of case 1
    ran: list[int] = []
    real = sweep.run_case

    def counting(params, **kwargs):
        ran.append(params["case"])
        return real(params, **kwargs)

    monkeypatch.setattr(sweep, "run_case", counting)
    with caplog.at_level("WARNING", logger="mm_pin"):
        rows = sweep.run_sweep(SMALL, tmp_path, workers=1, progress=False)  # said even without progress output
    assert ran == [1]
    notes = [r.getMessage() for r in caplog.records if "ignored line" in r.getMessage()]
    assert len(notes) == 1 and "ignored line 3 " in notes[0], notes
    assert reason in notes[0] and str(journal) in notes[0], notes
    fresh = sweep.run_sweep(SMALL, tmp_path / "fresh", workers=1, progress=False)
    assert [{k: v for k, v in r.items() if k != "wall_time"} for r in rows] == \
        [{k: v for k, v in r.items() if k != "wall_time"} for r in fresh]
    assert len(journal.read_text().splitlines()) == 5  # nothing deleted: the edited line stays, the case appended


def test_a_journal_begun_before_checksums_resumes_as_it_did(tmp_path, monkeypatch):
    """A journal whose header does not say its rows carry checksums (begun by an older mm_pin) keeps its rows:
    they are checked as before (columns, types, the spec's parameters) and none runs again."""
    sweep.run_sweep(SMALL, tmp_path, workers=1, progress=False)
    journal = tmp_path / sweep.JOURNAL_NAME
    lines = [json.loads(line) for line in journal.read_text().splitlines()]
    lines[0].pop("checksums")
    for row in lines[1:]:
        row.pop("checksum")
    journal.write_text("".join(json.dumps(x) + "\n" for x in lines))
    ran: list[int] = []
    monkeypatch.setattr(sweep, "run_case", lambda params, **kwargs: ran.append(params["case"]))
    rows = sweep.run_sweep(SMALL, tmp_path, workers=1, progress=False)
    assert ran == [] and [r["case"] for r in rows] == [r["case"] for r in lines[1:]]
    assert all("checksum" not in r for r in rows)


def test_a_journal_line_that_is_not_a_row_is_named_on_the_command_line(tmp_path):
    """A complete journal line that is not a JSON object (a hand-written note) is named in a warning of
    ``mm-pin sweep`` (even with --quiet), not dropped silently, and the finished rows are kept."""
    spec = tmp_path / "spec.toml"
    spec.write_text("[base]\nduration = 0.4\nwindow = [0.1, 0.2]\n[grid]\nkp = [16.0, 25.0]\n")
    out = tmp_path / "out"
    assert _run_cli("sweep", str(spec), "--workers", "1", "--out", str(out), "--quiet").returncode == 0
    journal = out / sweep.JOURNAL_NAME
    journal.write_text(journal.read_text() + "my note: case 1 looked odd\n")
    proc = _run_cli("sweep", str(spec), "--workers", "1", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("mm-pin: warning: sweep: ignored")]
    assert len(warnings) == 1 and "line 4" in warnings[0] and "not a JSON object" in warnings[0], proc.stderr
    assert len(sweep.read_table(out / sweep.TABLE_NAME)) == 2


def test_a_spec_of_exactly_the_case_limit_is_accepted(monkeypatch):
    """The limit is on more than MAX_CASES cases: a spec of exactly MAX_CASES (here lowered to 6) is expanded,
    one more case (in the same block or another) is refused."""
    monkeypatch.setattr(sweep, "MAX_CASES", 6)
    assert len(sweep.parse_spec({"grid": {"kp": [1.0, 2.0, 3.0], "kv": [1.0, 2.0]}})) == 6
    assert len(sweep.parse_spec({"grid": {"kp": [1.0, 2.0]}, "random": {"n": 4, "kv": [1.0, 2.0]}})) == 6
    with pytest.raises(InputError, match="7 cases, more than MAX_CASES = 6"):
        sweep.parse_spec({"grid": {"kp": [1.0, 2.0]}, "random": {"n": 5, "kv": [1.0, 2.0]}})
    with pytest.raises(InputError, match="7 cases, more than MAX_CASES = 6"):
        sweep.parse_spec({"random": {"n": 7, "kv": [1.0, 2.0]}})


def test_an_address_accepts_tcp_only_where_something_listens():
    """_accepts_tcp (which tells "nothing there" from "something that is not a scheduler"): a listening local
    port accepts, with or without tcp:// and a trailing slash, a closed one does not, nor a port that is not a
    number, nor another scheme (its security settings are the Dask client's)."""
    import socket

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        for address in (f"tcp://127.0.0.1:{port}", f"127.0.0.1:{port}", f"tcp://127.0.0.1:{port}/"):
            assert sweep._accepts_tcp(address, 5.0), address
        assert not sweep._accepts_tcp(f"tls://127.0.0.1:{port}", 5.0)
    assert not sweep._accepts_tcp(f"tcp://127.0.0.1:{port}", 5.0)  # closed now
    assert not sweep._accepts_tcp("tcp://127.0.0.1:port", 5.0)


def test_the_scheduler_probe_tells_a_scheduler_from_another_dask_server(monkeypatch):
    """The probe asks the server at the address who it is: a Scheduler passes, another Dask server (a Worker, a
    Nanny) is a SchedulerError naming what it is, and so is a reply that is no identity at all; the question is
    the identity operation, sent within the timeout given; a tls:// address is left to the Dask client."""
    pytest.importorskip("distributed")
    import distributed.comm

    asked: list = []

    class Comm:
        def __init__(self, reply) -> None:
            self.reply = reply

        async def write(self, message) -> None:
            asked.append(message)

        async def read(self):
            return self.reply

        def abort(self) -> None:
            pass

    def connect_to(reply):
        async def connect(address, timeout):
            asked.append((address, timeout))
            return Comm(reply)

        return connect

    monkeypatch.setattr(distributed.comm, "connect", connect_to({"type": "Scheduler", "id": "s"}))
    assert sweep._probe_scheduler("tcp://127.0.0.1:8786", 3.0) is None
    assert asked == [("tcp://127.0.0.1:8786", 3.0), {"op": "identity", "reply": True}]
    assert sweep._probe_scheduler("TCP://127.0.0.1:8786", 3.0) is None and len(asked) == 4  # the scheme in capitals
    monkeypatch.setattr(distributed.comm, "connect", connect_to({"type": "Worker"}))
    with pytest.raises(sweep.SchedulerError, match="tcp://127.0.0.1:8786 is a Dask Worker, not a scheduler"):
        sweep._probe_scheduler("tcp://127.0.0.1:8786", 3.0)
    monkeypatch.setattr(distributed.comm, "connect", connect_to("HTTP/1.1 400"))
    with pytest.raises(sweep.SchedulerError, match="127.0.0.1:8786 is something that answers Dask's identity "
                                                   "question with a str, not a scheduler"):
        sweep._probe_scheduler("127.0.0.1:8786", 3.0)
    asked.clear()
    assert sweep._probe_scheduler("tls://127.0.0.1:8786", 3.0) is None and asked == []
