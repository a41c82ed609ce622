"""`signloc localize --bag`: ROS 1, ROS 2 (.db3) and .mcap bags written with `rosbags`
from simulated campus runs (rendered sign photos, odometry) give the estimates of the
equivalent sequence file; the output bag reads back."""

from __future__ import annotations

import json
import math

import pytest
from bag_helpers import write_run_bag
from runs import OFFLINE_CONFIG, campus_run, localize_reference, same

from signloc.cli import main

pytestmark = pytest.mark.slow

pytest.importorskip("rosbags")


@pytest.fixture(scope="module")
def run(tmp_path_factory, campus):
    d = tmp_path_factory.mktemp("bag-run")
    cfg = d / "c.toml"
    cfg.write_text(OFFLINE_CONFIG)
    events, seq = campus_run(campus, d / "run", motion="odometry", signs=4, seed=21, photos=1,
                             t0=1_700_000_000.0)
    ref = localize_reference(seq, cfg, d / "ref.jsonl")
    return d, cfg, events, seq, ref


def _localize_bag(bag, cfg, out, *extra):
    return main(["localize", "--bag", str(bag), "--config", str(cfg), "--out", str(out),
                 "--odom-topic", "/odom", *extra])


@pytest.mark.parametrize("kind,raw", [("ros1", True), ("db3", False), ("mcap", False)])
def test_bag_replay_gives_the_estimates_of_the_sequence(run, kind, raw, tmp_path, campus):
    from rosbags.highlevel import AnyReader

    d, cfg, events, seq, ref = run
    name = {"ros1": "run.bag", "db3": "run_db3", "mcap": "run.mcap"}[kind]
    bag = write_run_bag(tmp_path / name, events, seq.parent, kind, raw_images=raw,
                        gt_graph=campus if kind == "db3" else None)
    topic = "/camera/image" if raw else "/camera/image/compressed"
    out_bag = tmp_path / {"ros1": "poses.bag", "db3": "poses", "mcap": "poses.mcap"}[kind]
    out = tmp_path / "results" / "run.jsonl"
    extra = []
    if kind == "ros1":  # ground truth from a side file, and the events read, for `eval`
        gt = tmp_path / "gt.jsonl"
        gt.write_text("".join(json.dumps({"t": e["t"], **e["gt"]}) + "\n" for e in events if e.get("gt")))
        extra = ["--gt", str(gt), "--out-sequence", str(tmp_path / "sequences" / "run.jsonl")]
    if kind == "db3":  # ground truth from a pose topic in the map frame
        extra = ["--gt-topic", "/gt", "--out-sequence", str(tmp_path / "sequences" / "run.jsonl")]
    assert _localize_bag(bag, cfg, out, "--image-topic", topic, "--rate", "0", "--out-bag", str(out_bag),
                         *extra) == 0
    got = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(got) == len(ref) == sum(e["type"] == "image" for e in events)
    for a, b in zip(got, ref, strict=True):
        assert not same(a, b), same(a, b)
    assert got[-1]["converged"]
    if kind in ("ros1", "db3"):
        derived = [json.loads(line) for line in (tmp_path / "sequences" / "run.jsonl").read_text().splitlines()]
        assert [e["type"] for e in derived] == [e["type"] for e in events]
        for d_, e in zip(derived, events, strict=True):
            assert d_["t"] == pytest.approx(e["t"], abs=1e-6)
            if e["type"] == "odometry":
                assert d_["delta"] == pytest.approx(e["delta"], abs=1e-9)
            else:
                assert d_["gt"]["node"] == e["gt"]["node"]
                assert (d_["gt"]["heading"] - e["gt"]["heading"] + 1) % (2 * math.pi) - 1 == pytest.approx(0, abs=1e-5)
        assert main(["eval", "--sequences", str(tmp_path / "sequences"), "--results", str(out.parent)]) == 0
    with AnyReader([out_bag]) as reader:
        (conn,) = reader.connections
        assert conn.topic == "/signloc/pose" and conn.msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped"
        msgs = [(ts, reader.deserialize(raw_, conn.msgtype)) for _, ts, raw_ in reader.messages()]
    assert len(msgs) == len(got)
    for (ts, m), rec in zip(msgs, got, strict=True):
        assert m.header.frame_id == "map"
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        assert abs(stamp - rec["t"]) < 1e-6 and abs(ts * 1e-9 - rec["t"]) < 1e-6
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == pytest.approx((rec["x"], rec["y"]))
        q = m.pose.pose.orientation
        assert (q.x, q.y, q.z ** 2 + q.w ** 2) == pytest.approx((0.0, 0.0, 1.0))
        dh = (2 * math.atan2(q.z, q.w) - rec["heading"] + math.pi) % (2 * math.pi) - math.pi
        assert abs(dh) < 1e-6
        cov = m.pose.covariance.reshape(6, 6)
        assert cov[0, 0] == pytest.approx(rec["covariance"][0][0])
        assert cov[5, 5] == pytest.approx(rec["covariance"][2][2])


def test_bag_rate_and_bad_bags(run, tmp_path, capsys):
    d, cfg, events, seq, ref = run
    bag = write_run_bag(tmp_path / "run.bag", events, seq.parent, "ros1")
    out = tmp_path / "res.jsonl"
    topic = "/camera/image/compressed"
    assert _localize_bag(bag, cfg, out, "--image-topic", topic, "--rate", "0.02") == 0
    got = [json.loads(line) for line in out.read_text().splitlines()]
    ts = [r["t"] for r in got]
    assert 1 <= len(got) < len(ref)
    assert all(b - a >= 50.0 for a, b in zip(ts, ts[1:], strict=False))
    capsys.readouterr()
    assert _localize_bag(bag, cfg, out, "--image-topic", "/nosuch") == 2
    err = capsys.readouterr().err
    assert "no topic '/nosuch'" in err and "/odom (nav_msgs/msg/Odometry)" in err
    assert main(["localize", "--bag", str(bag), "--out", str(out), "--image-topic", "/odom"]) == 2
    assert "carries nav_msgs/msg/Odometry" in capsys.readouterr().err
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\nnot really")
    assert _localize_bag(broken, cfg, out) == 2
    assert "cannot read the bag" in capsys.readouterr().err
    assert _localize_bag(bag, cfg, out, "--image-topic", topic, "--rate", "0", "--out-bag", str(bag)) == 2
    assert "never overwritten" in capsys.readouterr().err
    # a bad message half-way: exit 2 naming it, and no partial output bag is left behind
    first_image = next(i for i, e in enumerate(events) if e["type"] == "image")
    nan = {"type": "odometry", "delta": [float("nan"), 0.0, 0.0, 0.0], "t": events[first_image]["t"] + 0.1}
    bad = write_run_bag(tmp_path / "nan.bag", [*events[: first_image + 1], nan], seq.parent, "ros1")
    for name in ("poses.bag", "poses.mcap", "poses"):
        assert _localize_bag(bad, cfg, out, "--image-topic", topic, "--out-bag", str(tmp_path / name)) == 2
        assert "not finite" in capsys.readouterr().err
        assert not (tmp_path / name).exists()
