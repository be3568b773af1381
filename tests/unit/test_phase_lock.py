"""Phase-locked ticks (offboard/timing/phase_lock.py) on the fake clock: the grid slews
to just after the state arrivals (state age falls, the rate stays the period's, no two
ticks closer than the set fraction of a period) and falls back to free-running, saying
so, when the stream jitters, stalls or has another rate. Then the same through the app
on the in-memory transport with the scripted PX4 of tools/fuzz_offboard.py."""

from __future__ import annotations

import random

import pytest

from offboard.link.phases import ExitCode, Phase
from offboard.timing.phase_lock import PhaseLock
from offboard.timing.scheduler import TickScheduler
from tests.unit.test_offboard_app_parts import fly

T = 0.004
MARGIN = 1e-4
SLEW = 0.002  # s per s: 8 us per tick at 250 Hz
GAP = 0.95


def simulate(state_period_s=T, phase_s=0.6 * T, jitter_s=0.0, stall=None, n=1500, seed=1):  # noqa: ANN001
    """Ticks on a scheduler driven by the lock, states arriving at phase_s + i x period
    (+ uniform jitter; none during ``stall`` = (from, to)); while locked a tick whose
    state has not come by its deadline waits for it up to the hold bound, as the app
    does: per tick (deadline, age of the newest state at the tick, slew, locked)."""
    rng = random.Random(seed)
    lock = PhaseLock(T, MARGIN, SLEW, GAP)
    sched = TickScheduler(T, 0.0)
    arrivals: list[tuple[float, int]] = []
    i, out, now, last_used = 0, [], 0.0, None
    nxt = None  # the next state (arrival, time_usec), once drawn

    def draw(i):  # noqa: ANN001, ANN202
        t_state = i * state_period_s
        a = t_state + phase_s + (rng.uniform(0.0, jitter_s) if jitter_s else 0.0)
        return a, round(t_state * 1e6)

    for _ in range(n):
        k, d = sched.next_tick(now)
        now = d  # the loop wakes at its deadline
        until = d + (lock.hold_max_s if lock.locked else 0.0)
        while True:  # the states that arrived before this deadline (or in the hold)
            if nxt is None:
                nxt = draw(i)
            a, t_us = nxt
            fresh = arrivals and arrivals[-1][1] != last_used
            if a > d and (fresh or a > until):
                break
            if stall is None or not (stall[0] <= a < stall[1]):
                arrivals.append((a, t_us))
                now = max(now, a)  # held: the tick runs at the arrival
            i, nxt = i + 1, None
        arrivals = arrivals[-50:]
        age = now - arrivals[-1][0] if arrivals else float("nan")
        last_used = arrivals[-1][1] if arrivals else None
        slew = lock.update(arrivals, sched.deadline_s(k + 1), now)
        sched.shift(slew)
        out.append((now, age, slew, lock.locked))
    return lock, out


def test_the_lock_converges_state_age_falls_rate_unchanged():
    lock, ticks = simulate()
    ages = [a for _, a, _, _ in ticks]
    assert ages[10] == pytest.approx(0.4 * T, abs=1e-6)  # before the lock: 0.4 T late
    assert lock.locked and lock.changes == [lock.changes[0]]
    assert lock.changes[0].startswith("phase lock: locked")
    settled = ages[-200:]
    assert max(settled) <= MARGIN + 1e-6  # just after the arrival, within the margin
    assert min(settled) >= 0.0  # and never before it (the state is there)
    gaps = [b[0] - a[0] for a, b in zip(ticks, ticks[1:], strict=False)]
    assert min(gaps) >= GAP * T - 1e-12  # never two ticks closer than 0.95 T
    assert max(abs(s) for _, _, s, _ in ticks) <= SLEW * T + 1e-15  # bounded slew
    # converged: the rate is the period's again (no residual slew)
    assert sum(gaps[-200:]) / 200 == pytest.approx(T, rel=1e-6)


def test_a_late_side_jitter_widens_the_margin_by_what_the_hold_does_not_cover():
    lock, ticks = simulate(jitter_s=0.2 * T)  # spread 0.16 T: still locked
    assert lock.locked
    # uniform jitter of 0.2 T: p50 - p10 of the phases is 0.08 T (of 50 arrivals)
    assert lock.margin_s == pytest.approx(MARGIN + 0.08 * T - lock.hold_max_s, abs=0.03 * T)
    assert lock.margin_s > MARGIN
    # nearly every tick finds the state of its period (age below the jitter band)
    settled = [a for _, a, _, _ in ticks[-300:]]
    assert sum(a <= 0.25 * T for a in settled) / len(settled) > 0.95
    # held ticks included, no two ticks closer than the gap
    times = [t for t, _, _, _ in ticks]
    assert min(b - a for a, b in zip(times, times[1:], strict=False)) >= GAP * T - 1e-12
    # no jitter: the margin is the least one
    assert simulate()[0].margin_s == pytest.approx(MARGIN)


def test_jitter_falls_back_to_free_running_and_says_so():
    lock, ticks = simulate(jitter_s=0.9 * T)
    assert not lock.locked and "jitter" in lock.reason
    assert all(s == 0.0 for _, _, s, _ in ticks)  # the grid never moved
    assert len(lock.changes) == 1 and "free-running: state arrivals jitter" in lock.changes[0]


def test_another_state_rate_falls_back_to_free_running():
    lock, ticks = simulate(state_period_s=0.01)  # 100 Hz states, 250 Hz ticks
    assert not lock.locked and "differs from the control period" in lock.reason
    assert all(s == 0.0 for _, _, s, _ in ticks)


def test_a_stall_unlocks_then_relocks():
    lock, ticks = simulate(stall=(2.0, 2.5), n=1200)
    assert any("stalled" in c for c in lock.changes)
    i_stall = next(i for i, (d, *_r) in enumerate(ticks) if d > 2.0 + 5.5 * T)
    assert not ticks[i_stall][3] and ticks[i_stall][2] == 0.0
    assert ticks[-1][3]  # locked again after the stall
    assert lock.changes[-1].startswith("phase lock: locked")


def deliver_states(app, veh_end, vehicle, clock, t_state, until, k):  # noqa: ANN001, ANN201
    """The scripted vehicle's states from ``t_state`` on that are due by ``until``, each
    received by the app at its own time; the time of the next state."""
    while t_state <= until:
        clock.t = t_state
        for data in vehicle.telemetry(t_state, k):
            veh_end.send(data)
        app.pump.receive()
        t_state += app.period_s
    return t_state


def answer_requests(app, veh_end, vehicle, clock, d):  # noqa: ANN001, ANN201
    """At the deadline ``d``: the vehicle answers what the app sent, the app reads it."""
    clock.t = d
    for data, _addr in veh_end.recv_all():
        for reply in vehicle.handle(data, d):
            veh_end.send(reply)
    app.pump.receive()


def test_the_app_phase_locks_its_ticks_on_the_memory_transport():
    """offboard's real-time tick routine with the scripted vehicle streaming states at
    its own phase: the tick grid locks on, the state age falls, the rate is kept."""
    app, veh_end, vehicle, clock, k = fly(5)
    assert app.session.phase is Phase.FLY
    sched = TickScheduler(app.period_s, clock.now_s())
    period = app.period_s
    t_state = clock.now_s() + 0.55 * period  # the vehicle's stream: 0.45 T after a deadline
    deadlines, ages, rx_ages = [], [], []
    for _ in range(1200):
        kk, d = sched.next_tick(clock.now_s())
        t_state = deliver_states(app, veh_end, vehicle, clock, t_state, d, k)
        answer_requests(app, veh_end, vehicle, clock, d)
        app.pump.poll_session()
        app.realtime_tick(sched, kk, d, d)
        deadlines.append(d)
        ages.append(app.recorder.timing.state_age_s[-1])  # through TIMESYNC
        rx_ages.append(d - app.pump.latest_rx_s)  # since the state's arrival
        k += 1
    assert app.session.phase is Phase.FLY and app.phase_lock.locked
    assert rx_ages[10] == pytest.approx(0.45 * period)  # free-running: the state waited
    margin = app.cfg.scheduler.align_margin_s
    assert max(rx_ages[-200:]) <= margin + 1e-9  # locked: just after its arrival
    # the state age (the scripted vehicle's TIMESYNC answers add a constant) fell as much
    assert ages[10] - max(ages[-200:]) == pytest.approx(0.45 * period - margin, abs=1e-5)
    assert "jitter" in app.phase_lock.changes[0]  # the old phase in the window, at first
    assert app.phase_lock.changes[-1].startswith("phase lock: locked")
    gaps = [b - a for a, b in zip(deadlines, deadlines[1:], strict=False)]
    assert min(gaps) >= 0.95 * period - 1e-12
    assert sum(gaps[-200:]) / 200 == pytest.approx(period, rel=1e-6)
    st = app.summary(ExitCode.OK, "")["link"]["phase_lock"]
    assert st["locked"] and st["slew_max_per_tick_us"] == pytest.approx(8.0)


def test_a_marginal_stream_does_not_make_it_hunt():
    """Jitter at the fall-back threshold: each return to the lock waits RELOCK_TICKS
    good ticks, so the lock changes at most once per that many ticks."""
    from offboard.timing.phase_lock import RELOCK_TICKS

    for jitter in (0.30, 0.31, 0.32):
        lock, ticks = simulate(jitter_s=jitter * T, n=1500)
        assert 0 < len(lock.changes) <= len(ticks) / RELOCK_TICKS
        flips = [i for i in range(1, len(ticks)) if ticks[i][3] != ticks[i - 1][3]]
        relocks = [i for i in flips if ticks[i][3]]
        assert all(b - a > RELOCK_TICKS for a, b in zip(flips, flips[1:], strict=False)
                   if b in relocks)  # fmt: skip


def test_a_state_just_after_the_deadlines_is_caught_the_short_way_round():
    """States that come 0.02 T after each deadline wait 0.98 T: the grid moves later by
    0.02 T + the margin (the short way, ~23 ticks at the slew bound), not 0.98 T
    earlier (~490 ticks)."""
    lock, ticks = simulate(phase_s=0.02 * T, n=300)
    ages = [a for _, a, _, _ in ticks]
    assert ages[10] == pytest.approx(0.98 * T, abs=1e-6)
    assert lock.locked
    slews = [s for _, _, s, _ in ticks]
    assert all(s >= -1e-12 for s in slews)  # never earlier
    assert sum(slews) == pytest.approx(0.02 * T + MARGIN, abs=1e-6)
    assert max(ages[100:]) <= MARGIN + 1e-6  # locked within 100 ticks
    gaps = [b[0] - a[0] for a, b in zip(ticks, ticks[1:], strict=False)]
    assert min(gaps) >= T - 1e-12 and max(gaps) <= T + SLEW * T + 1e-12


def test_a_late_state_is_held_for_within_the_gap():
    """Locked on the memory transport, the state of one tick comes after its deadline:
    the tick waits for it (and answers it) instead of resending for the old one; a
    state that is not there at all is not waited for beyond the bound. The hold bound
    keeps the next tick at least the gap fraction of a period away."""
    app, veh_end, vehicle, clock, k = fly(5)
    lock = app.phase_lock
    period = app.period_s
    assert lock.hold_max_s == pytest.approx((1 - 0.95) * period - 0.002 * period)
    sched = TickScheduler(period, clock.now_s())
    t_state = clock.now_s() + 0.55 * period
    held, answered = [], []
    for i in range(400):
        kk, d = sched.next_tick(clock.now_s())
        late = i >= 300 and i % 10 == 0 and lock.locked  # this tick's state is late
        # a late state is not there by the deadline: it comes during the hold (below)
        until = d - 0.5 * period if late else d
        t_state = deliver_states(app, veh_end, vehicle, clock, t_state, until, k)
        answer_requests(app, veh_end, vehicle, clock, d)
        if late:  # it is in the socket now: the hold finds it
            for data in vehicle.telemetry(t_state, k):
                veh_end.send(data)
            t_state += period
        before = app.session.latest.time_usec
        hold = app._hold_for_late_state(d)
        app.realtime_tick(sched, kk, d, d, hold)
        rec_usec = app.session.latest.time_usec
        if late:
            held.append((before, rec_usec))
        answered.append(app._last_tick_usec)
        k += 1
    assert lock.locked and held
    # each late tick answered the late state (one period newer), not the old one
    assert all(after - before == round(period * 1e6) for before, after in held)
    assert all(b - a == round(period * 1e6) for a, b in zip(answered[300:], answered[301:],
                                                           strict=False))  # fmt: skip
    # no state in the socket: no hold at all
    assert app._hold_for_late_state(clock.now_s()) == 0.0
