"""The arbiter's rules, each in simulated time."""

import math

import pytest

from coego_nav.arbiter import Arbiter
from coego_nav.config import ArbiterConfig, ConfigError, load_nav_config
from coego_nav.messages import ChangeReason, Twist, VelocityCommand

DT = 0.02


def cmd(source, t, vx=0.0, vy=0.0, wz=0.0, active=True):
    return VelocityCommand(t, source, Twist(vx, vy, wz), active)


def run(arb, t0, t1, feeds=()):
    """Tick from t0 to t1; `feeds` are callables f(t) -> list of commands to submit first."""
    outs = []
    t = t0
    while t < t1 - 1e-9:
        for feed in feeds:
            for c in feed(t):
                arb.submit(c, received=t)
        outs.append(arb.tick(t))
        t = round(t + DT, 6)
    return outs


def apf(vx=0.6):
    return lambda t: [cmd("apf", t, vx)]


def test_apf_alone_drives_with_acceleration_limit_then_full_speed():
    arb = Arbiter(ArbiterConfig(recovery_ramp_s=0.0))
    outs = run(arb, 0.0, 2.0, [apf(0.6)])
    assert outs[-1].selected == "apf" and outs[-1].twist.vx == pytest.approx(0.6)
    steps = [b.twist.vx - a.twist.vx for a, b in zip(outs, outs[1:], strict=False)]
    assert max(steps) <= arb.cfg.limits.ax_max * DT + 1e-9  # never faster than the accel limit


def test_brake_from_phone_wins_over_apf_and_is_immediate():
    arb = Arbiter(ArbiterConfig())
    run(arb, 0.0, 2.0, [apf(0.6)])
    outs = run(arb, 2.0, 2.1, [apf(0.6), lambda t: [cmd("phone", t)]])  # v = 0, active
    assert outs[0].selected == "phone" and outs[0].braking
    assert outs[0].twist == Twist()  # not ramped down: braking is immediate
    (change,) = outs[0].events
    assert change.reason is ChangeReason.OVERRIDE and change.previous == "apf" and change.braking


def test_paper_rule_would_miss_the_brake_but_the_active_flag_does_not():
    arb = Arbiter(ArbiterConfig())
    run(arb, 0.0, 1.0, [apf(0.6)])
    inactive_zero = run(arb, 1.0, 1.2, [apf(0.6), lambda t: [cmd("phone", t, active=False)]])
    assert inactive_zero[-1].selected == "apf"  # an inactive phone message does not override


def test_phone_silent_hands_back_to_apf_after_its_timeout():
    cfg = ArbiterConfig()
    arb = Arbiter(cfg)
    run(arb, 0.0, 1.0, [apf(), lambda t: [cmd("phone", t)]])
    assert arb.selected == "phone"
    outs = run(arb, 1.0, 1.6, [apf()])  # the phone stops talking
    switched = next(o for o in outs if o.selected == "apf")
    assert switched.stamp - 0.98 == pytest.approx(cfg.inputs["phone"].timeout_s, abs=2 * DT)
    assert switched.events[0].reason is ChangeReason.STALE


def test_apf_silent_means_stop_repeated_never_silence():
    arb = Arbiter(ArbiterConfig())
    run(arb, 0.0, 1.0, [apf()])
    outs = run(arb, 1.0, 2.0)
    stopped = [o for o in outs if o.selected == "stop"]
    assert stopped and all(o.twist == Twist() and o.braking for o in stopped)
    assert stopped[0].stamp - 0.98 == pytest.approx(0.3, abs=2 * DT)
    assert [e.reason for o in outs for e in o.events] == [ChangeReason.STALE]  # one event
    assert len(stopped) == len([o for o in outs if o.stamp >= stopped[0].stamp])


def test_estop_beats_everything_and_can_start_engaged_until_first_heartbeat():
    arb = Arbiter(ArbiterConfig(estop_start_engaged=True, recovery_ramp_s=0.0))
    outs = run(arb, 0.0, 0.5, [apf(), lambda t: [cmd("phone", t, 0.3, active=True)]])
    assert all(o.selected == "estop" and o.twist == Twist() for o in outs)
    arb.estop(False, received=0.5)
    outs = run(arb, 0.5, 1.0, [apf()])  # the phone's last command is still fresh at first
    assert outs[0].events[0].reason is ChangeReason.RECOVERED and outs[0].selected == "phone"
    assert outs[-1].selected == "apf"
    arb.estop(True, received=1.0)
    out = arb.tick(1.0)
    assert out.selected == "estop" and out.twist == Twist()


def test_estop_heartbeat_timeout_engages_the_lock():
    arb = Arbiter(ArbiterConfig(estop_heartbeat_timeout_s=0.2))
    arb.estop(False, received=0.0)
    run(arb, 0.0, 0.2, [apf()])
    out = run(arb, 0.2, 0.5, [apf()])[-1]  # heartbeats stopped
    assert out.selected == "estop" and out.braking


def test_hold_after_override_then_recovery_ramp_without_chatter():
    cfg = ArbiterConfig(hold_s=0.5, recovery_ramp_s=1.0)
    arb = Arbiter(cfg)
    run(arb, 0.0, 2.0, [apf(0.6)])
    run(arb, 2.0, 2.5, [apf(0.6), lambda t: [cmd("phone", t)]])  # braking
    outs = run(arb, 2.5, 5.0, [apf(0.6), lambda t: [cmd("phone", t, active=False)]])
    back = next(i for i, o in enumerate(outs) if o.selected == "apf")
    assert outs[back].stamp - 2.5 == pytest.approx(cfg.hold_s, abs=2 * DT)  # held, not at once
    assert all(o.twist == Twist() for o in outs[:back])  # the brake is held
    ramp = [o.twist.vx for o in outs[back:]]
    elapsed = [o.stamp - outs[back].stamp for o in outs[back:]]
    vmax = cfg.limits.vx_max  # the speed limit itself ramps up from zero
    assert all(v <= vmax * min(1.0, e / cfg.recovery_ramp_s) + 1e-9
               for v, e in zip(ramp, elapsed, strict=True))
    assert ramp[-1] == pytest.approx(0.6)
    changes = [e.reason for o in outs for e in o.events]
    assert changes == [ChangeReason.RECOVERED]  # one switch back, no chatter


def test_deadband_and_velocity_clamps():
    arb = Arbiter(ArbiterConfig(eps=0.05, recovery_ramp_s=0.0))
    out = run(arb, 0.0, 3.0, [lambda t: [cmd("apf", t, 2.0, 0.03, -0.04)]])[-1]
    assert out.twist.vx == pytest.approx(arb.cfg.limits.vx_max)  # clamped, not rejected
    assert out.twist.vy == 0.0 and out.twist.wz == 0.0  # inside the deadband


@pytest.mark.parametrize("bad, why", [
    (cmd("apf", 0.0, math.nan), "non-finite"),
    (cmd("apf", 0.0, 50.0), "absurd"),
    (cmd("lidar", 0.0, 0.1), "unknown source"),
    ("not a command", "not a VelocityCommand"),
])
def test_bad_commands_are_rejected_counted_and_never_raise(bad, why):
    arb = Arbiter(ArbiterConfig())
    assert arb.submit(bad, received=0.0) is False
    assert arb.counters["rejected"] == 1 and why in arb.errors[-1]
    assert arb.tick(0.0).twist == Twist()


def test_reordered_commands_and_clock_going_backwards():
    arb = Arbiter(ArbiterConfig())
    assert arb.submit(cmd("apf", 1.0, 0.5), received=1.0)
    assert not arb.submit(cmd("apf", 0.5, 0.5), received=1.01)  # older stamp: replayed
    arb.tick(1.02)
    out = arb.tick(0.5)  # the clock went backwards: hold still, count it
    assert out.twist == Twist() and out.braking and arb.counters["clock_backwards"] == 1


def test_arbiter_config_is_validated_and_loaded_from_toml(tmp_path):
    path = tmp_path / "nav.toml"
    path.write_text("[arbiter]\nhold_s = 0.8\n[arbiter.inputs.teleop]\npriority = 60\n"
                    "timeout_s = 1.0\n")
    cfg = load_nav_config(path)
    assert cfg.arbiter.hold_s == 0.8 and cfg.arbiter.inputs["teleop"].priority == 60
    assert cfg.arbiter.inputs["phone"].timeout_s == 0.25  # the others keep their defaults
    with pytest.raises(ConfigError, match="priority"):
        ArbiterConfig(inputs={"apf": {"priority": 300, "timeout_s": 0.3}})
    with pytest.raises(ConfigError, match="unknown field"):
        load_nav_config(None, {"arbiter": {"hold": 1.0}})


def test_apf_silent_is_a_stop_even_while_the_phone_says_inactive():
    arb = Arbiter(ArbiterConfig())
    phone_quiet = lambda t: [cmd("phone", t, active=False)]  # noqa: E731
    run(arb, 0.0, 1.0, [apf(), phone_quiet])
    out = run(arb, 1.0, 1.5, [phone_quiet])[-1]
    assert out.selected == "stop" and out.braking
    idle = run(arb, 1.5, 2.0, [lambda t: [cmd("apf", t, active=False)], phone_quiet])[-1]
    assert idle.selected == "idle" and idle.twist == Twist()  # arrived: nothing to do
