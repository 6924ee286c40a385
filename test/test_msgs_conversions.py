"""packing_msgs_py: round trips through the messages, and every malformed input rejected.

Needs the generated packing_msgs package: run `scripts/build_interfaces.sh .venv` first.
"""
from __future__ import annotations

import array
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

pytest.importorskip("packing_msgs",
                    reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")

from builtin_interfaces.msg import Time  # noqa: E402
from packing_msgs.msg import Placement  # noqa: E402
from packing_msgs.srv import ApplyPlacement, PlanPacking  # noqa: E402
from packing_msgs_py.plan import EpisodeMetrics, PackingPlan, PlannedPlacement  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from packing_msgs_py import (  # noqa: E402
    VIEW_NAMES,
    MessageValidationError,
    catalog_to_msg,
    heightmap_to_image,
    image_to_heightmap,
    message_to_dict,
    metrics_to_msg,
    msg_to_catalog,
    msg_to_metrics,
    msg_to_object_views,
    msg_to_placement,
    msg_to_pose,
    object_views_to_msg,
    placement_to_msg,
    placements_to_array,
    plan_to_response,
    pose_to_msg,
    response_to_dict,
)

PROPERTY_SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None)

finite_float32 = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=32)
heightmaps = hnp.arrays(np.float32,
                        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=40),
                        elements=finite_float32)
coordinates = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
positions = st.tuples(coordinates, coordinates, coordinates)


@st.composite
def unit_quaternions(draw) -> tuple[float, float, float, float]:
    raw = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 4)))
    norm = np.linalg.norm(raw)
    if norm < 1e-3:
        return (0.0, 0.0, 0.0, 1.0)
    x, y, z, w = (float(v) for v in raw / norm)
    return x, y, z, w


@st.composite
def planned_placements(draw) -> PlannedPlacement:
    return PlannedPlacement(
        step=draw(st.integers(0, 1000)),
        object_id=draw(st.integers(0, 2**32 - 1)),
        object_name=draw(st.sampled_from(["ycb/024_bowl", "ycb/011_banana", "pybullet/007"])),
        mesh_path=draw(st.text(min_size=0, max_size=30)),
        scale=draw(st.floats(0.8, 1.2)),
        position=draw(positions),
        quaternion=draw(unit_quaternions()),
        orientation_index=draw(st.integers(0, 23)),
        score=draw(st.floats(-1e9, 1e9)),
        stable=draw(st.booleans()),
        inside_box=draw(st.booleans()),
        settled_position=draw(positions),
        settled_quaternion=draw(unit_quaternions()),
        planning_time_s=draw(st.floats(0.0, 100.0)),
    )


episode_metrics = st.builds(
    EpisodeMetrics,
    compactness=st.floats(0.0, 1.0), pyramidality=st.floats(0.0, 1.0),
    stability=st.floats(0.0, 1.0), packed=st.integers(0, 2**32 - 1),
    latency_s=st.floats(0.0, 1e3), objective=st.floats(0.0, 1.25),
)


def assert_same_placement(actual: PlannedPlacement, expected: PlannedPlacement) -> None:
    exact_fields = ("step", "object_id", "object_name", "mesh_path", "scale", "position",
                    "orientation_index", "score", "stable", "inside_box", "settled_position",
                    "planning_time_s")
    for name in exact_fields:
        assert getattr(actual, name) == getattr(expected, name), name
    np.testing.assert_allclose(actual.quaternion, expected.quaternion, atol=1e-12)
    np.testing.assert_allclose(actual.settled_quaternion, expected.settled_quaternion, atol=1e-12)


def example_placement(object_id: int = 3, step: int = 0) -> PlannedPlacement:
    return PlannedPlacement(
        step=step, object_id=object_id, object_name="ycb/024_bowl", mesh_path="/m/bowl.obj",
        scale=1.1, position=(0.1, 0.2, 0.05), quaternion=(0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)),
        orientation_index=2, score=0.7, stable=True, inside_box=True,
        settled_position=(0.1, 0.2, 0.049), settled_quaternion=(0.0, 0.0, 0.0, 1.0),
        planning_time_s=0.25)


def example_image() -> Image:
    return heightmap_to_image(np.full((4, 5), 0.1, dtype=np.float32))


# ---- heightmaps ----

@PROPERTY_SETTINGS
@given(heightmaps)
def test_heightmap_round_trips_exactly(heightmap):
    msg = heightmap_to_image(heightmap)
    rows, columns = heightmap.shape
    assert (msg.height, msg.width, msg.encoding, msg.is_bigendian) == (rows, columns, "32FC1", 0)
    assert msg.step == 4 * columns
    assert bytes(msg.data) == heightmap.astype("<f4").tobytes()  # row-major, little endian
    decoded = image_to_heightmap(msg, expected_shape=(rows, columns))
    assert decoded.dtype == np.float32
    np.testing.assert_array_equal(decoded, heightmap)


@PROPERTY_SETTINGS
@given(heightmaps)
def test_heightmap_survives_serialization(heightmap):
    wire = serialize_message(heightmap_to_image(heightmap, frame_id="box", stamp=Time(sec=5)))
    msg = deserialize_message(wire, Image)
    assert msg.header.frame_id == "box" and msg.header.stamp.sec == 5
    np.testing.assert_array_equal(image_to_heightmap(msg), heightmap)


def test_float64_heightmap_is_sent_as_float32_metres():
    heightmap = np.array([[0.0, 0.125], [0.375, 0.0625]])  # exact in float32
    decoded = image_to_heightmap(heightmap_to_image(heightmap))
    assert decoded.dtype == np.float32
    np.testing.assert_array_equal(decoded, heightmap)


def test_16uc1_image_is_read_as_millimetres():
    millimetres = np.array([[0, 125, 300], [7, 65535, 1]], dtype="<u2")
    msg = Image(height=2, width=3, encoding="16UC1", is_bigendian=0, step=6,
                data=array.array("B", millimetres.tobytes()))
    np.testing.assert_allclose(image_to_heightmap(msg), millimetres / 1000.0, rtol=1e-6)


def test_padded_rows_are_cropped():
    heightmap = np.arange(6, dtype=np.float32).reshape(2, 3)
    padded = np.zeros((2, 4), dtype="<f4")
    padded[:, :3] = heightmap
    padded[:, 3] = 99.0
    msg = Image(height=2, width=3, encoding="32FC1", step=16,
                data=array.array("B", padded.tobytes()))
    np.testing.assert_array_equal(image_to_heightmap(msg), heightmap)


def test_image_from_a_list_of_ints_is_accepted():
    heightmap = np.array([[0.5, 0.25]], dtype=np.float32)
    msg = Image(height=1, width=2, encoding="32FC1", step=8, data=list(heightmap.tobytes()))
    np.testing.assert_array_equal(image_to_heightmap(msg), heightmap)


@pytest.mark.parametrize("encoding", ["rgb8", "mono8", "32FC3", "64FC1", ""])
def test_wrong_encoding_is_rejected_naming_accepted_ones(encoding):
    msg = example_image()
    msg.encoding = encoding
    with pytest.raises(MessageValidationError,
                       match=r"encoding .*accepted encodings are 32FC1.*16UC1"):
        image_to_heightmap(msg)


def test_wrong_size_is_rejected():
    with pytest.raises(MessageValidationError,
                       match=r"4 x 5 pixels .* 200 x 200 heightmap was expected"):
        image_to_heightmap(example_image(), expected_shape=(200, 200))


def test_step_shorter_than_a_row_is_rejected():
    msg = example_image()
    msg.step = 16
    with pytest.raises(MessageValidationError,
                       match=r"step is 16 bytes but a row of 5 32FC1 pixels needs 20"):
        image_to_heightmap(msg)


def test_step_inconsistent_with_data_length_is_rejected():
    msg = example_image()
    msg.step = 24
    with pytest.raises(MessageValidationError,
                       match=r"data holds 80 bytes but step x height = 24 x 4 = 96"):
        image_to_heightmap(msg)


def test_truncated_data_is_rejected():
    msg = example_image()
    msg.data = msg.data[:-3]
    with pytest.raises(MessageValidationError, match=r"data holds 77 bytes .*truncated"):
        image_to_heightmap(msg)


def test_big_endian_is_rejected():
    msg = example_image()
    msg.is_bigendian = 1
    with pytest.raises(MessageValidationError, match="big-endian"):
        image_to_heightmap(msg)


def test_empty_image_is_rejected():
    with pytest.raises(MessageValidationError, match=r"empty \(0 x 0 pixels\)"):
        image_to_heightmap(Image(encoding="32FC1"))


def test_non_finite_pixels_are_counted():
    heightmap = np.zeros((3, 3), dtype=np.float32)
    heightmap[0, 0] = heightmap[1, 2] = np.nan
    heightmap[2, 2] = np.inf
    msg = heightmap_to_image(np.zeros((3, 3)))
    msg.data = array.array("B", heightmap.astype("<f4").tobytes())
    with pytest.raises(MessageValidationError, match=r"2 NaN and 1 infinite values out of 9"):
        image_to_heightmap(msg)


def test_non_finite_heightmap_is_not_sent():
    with pytest.raises(MessageValidationError, match=r"1 NaN and 0 infinite"):
        heightmap_to_image(np.array([[0.0, np.nan]]))


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((2, 2, 2)), np.zeros((0, 4))])
def test_heightmap_must_be_a_non_empty_2d_array(bad):
    with pytest.raises(MessageValidationError, match="non-empty 2-D array"):
        heightmap_to_image(bad)


@pytest.mark.parametrize("bad", [np.zeros((2, 2), dtype=bool), np.zeros((2, 2), dtype=complex),
                                 np.full((2, 2), "a")])
def test_heightmap_must_hold_real_numbers(bad):
    with pytest.raises(MessageValidationError, match="must hold real numbers"):
        heightmap_to_image(bad)


def test_transposed_heightmap_keeps_its_layout():
    heightmap = np.arange(12, dtype=np.float32).reshape(3, 4).T
    np.testing.assert_array_equal(image_to_heightmap(heightmap_to_image(heightmap)), heightmap)


# ---- poses ----

@PROPERTY_SETTINGS
@given(positions, unit_quaternions())
def test_pose_round_trips(position, quaternion):
    position_back, quaternion_back = msg_to_pose(pose_to_msg(position, quaternion))
    assert position_back.shape == (3,)
    assert tuple(position_back) == position
    np.testing.assert_allclose(quaternion_back, quaternion, atol=1e-12)
    assert math.isclose(np.linalg.norm(quaternion_back), 1.0, abs_tol=1e-12)


def test_nearly_unit_quaternion_is_normalised():
    msg = pose_to_msg((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0005))
    assert msg.orientation.w == 1.0


@pytest.mark.parametrize("quaternion",
                         [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.01), (1.0, 1.0, 0.0, 0.0)])
def test_bad_quaternion_is_rejected(quaternion):
    with pytest.raises(MessageValidationError, match=r"has norm .* unit quaternion"):
        pose_to_msg((0.0, 0.0, 0.0), quaternion)


def test_bad_quaternion_in_a_message_is_rejected():
    msg = pose_to_msg((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    msg.orientation.w = 0.5
    with pytest.raises(MessageValidationError, match=r"norm 0\.5"):
        msg_to_pose(msg)


@pytest.mark.parametrize("position", [(0.0, np.nan, 0.0), (np.inf, 0.0, 0.0)])
def test_non_finite_position_is_rejected(position):
    with pytest.raises(MessageValidationError, match="position must be finite"):
        pose_to_msg(position, (0.0, 0.0, 0.0, 1.0))


def test_position_needs_three_numbers():
    with pytest.raises(MessageValidationError, match="position must be 3 numbers"):
        pose_to_msg((0.0, 1.0), (0.0, 0.0, 0.0, 1.0))


# ---- placements and metrics ----

@PROPERTY_SETTINGS
@given(planned_placements())
def test_placement_round_trips(placement):
    msg = deserialize_message(serialize_message(placement_to_msg(placement)), Placement)
    assert_same_placement(msg_to_placement(msg, step=placement.step), placement)


def test_placement_message_fields_are_the_contract():
    msg = placement_to_msg(example_placement())
    assert (msg.object_id, msg.object_name, msg.orientation_index) == (3, "ycb/024_bowl", 2)
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (0.1, 0.2, 0.05)
    assert msg.pose.orientation.z == pytest.approx(math.sqrt(0.5))
    assert msg.settled_pose.position.z == 0.049
    assert msg.planning_time == 0.25 and msg.stable and msg.inside_box


def test_placement_with_bad_values_is_rejected():
    with pytest.raises(MessageValidationError, match="scale must be positive"):
        placement_to_msg(PlannedPlacement(**{**vars(example_placement()), "scale": 0.0}))
    with pytest.raises(MessageValidationError, match=r"object_id must be in \[0, 4294967295\]"):
        placement_to_msg(PlannedPlacement(**{**vars(example_placement()), "object_id": -1}))
    with pytest.raises(MessageValidationError, match="unit quaternion"):
        placement_to_msg(PlannedPlacement(**{**vars(example_placement()),
                                             "settled_quaternion": (0.0, 0.0, 0.0, 2.0)}))


@PROPERTY_SETTINGS
@given(episode_metrics)
def test_metrics_round_trip(metrics):
    assert msg_to_metrics(metrics_to_msg(metrics)) == metrics


def test_non_finite_metric_is_rejected():
    with pytest.raises(MessageValidationError, match="compactness must be a finite number"):
        metrics_to_msg(EpisodeMetrics(math.nan, 0.5, 1.0, 3, 0.2, 0.5))


def test_placements_array_keeps_order_and_header():
    placements = [example_placement(object_id=i, step=i) for i in (7, 2, 5)]
    msg = placements_to_array(placements, frame_id="box", stamp=Time(sec=3, nanosec=4))
    assert msg.header.frame_id == "box"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 4)
    assert [p.object_id for p in msg.placements] == [7, 2, 5]
    for item, expected in zip(msg.placements, placements):
        assert_same_placement(msg_to_placement(item, step=expected.step), expected)


def test_unknown_stamp_type_is_rejected():
    with pytest.raises(MessageValidationError, match="stamp must be None"):
        placements_to_array([], stamp=12.5)


# ---- catalog ----

def example_views(rows: int = 6, columns: int = 5) -> np.ndarray:
    return np.stack([np.full((rows, columns), 0.01 * (i + 1), dtype=np.float32)
                     for i in range(len(VIEW_NAMES))])


@PROPERTY_SETTINGS
@given(hnp.arrays(np.float32, st.tuples(st.just(6), st.integers(1, 20), st.integers(1, 20)),
                  elements=st.floats(0.0, 0.5, width=32)))
def test_object_views_round_trip(views):
    msg = object_views_to_msg(4, "ycb/011_banana", "/m/banana.obj", 0.9, 1.5e-4,
                              (0.2, 0.05, 0.04), views)
    fields = msg_to_object_views(msg)
    assert fields["object_id"] == 4
    assert (fields["name"], fields["mesh_path"]) == ("ycb/011_banana", "/m/banana.obj")
    assert (fields["scale"], fields["volume"]) == (0.9, 1.5e-4)
    np.testing.assert_array_equal(fields["size"], [0.2, 0.05, 0.04])
    np.testing.assert_array_equal(fields["views"], views)


def test_object_views_carry_a_known_shape_difficulty_or_none():
    msg = object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.1), example_views(), difficulty="hard")
    assert msg_to_object_views(msg)["difficulty"] == "hard"
    assert object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.1), None).difficulty == ""
    with pytest.raises(MessageValidationError, match="difficulty must be 'easy', 'hard' or ''"):
        object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.1), None, difficulty="medium")
    msg.difficulty = "Hard"
    with pytest.raises(MessageValidationError, match="object 1: difficulty must be"):
        msg_to_object_views(msg)


def test_views_need_six_of_one_shape():
    with pytest.raises(MessageValidationError, match=r"shape \(6, rows, columns\)"):
        object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.1), example_views()[:5])
    msg = object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.1), example_views())
    msg.views = msg.views[:5]
    with pytest.raises(MessageValidationError, match="has 5 views; 6 are needed"):
        msg_to_object_views(msg)
    msg = object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.1), example_views())
    msg.views[3] = heightmap_to_image(np.zeros((3, 3)))
    with pytest.raises(MessageValidationError,
                       match=r"right view: .*3 x 3 pixels .* 6 x 5 heightmap"):
        msg_to_object_views(msg)


def test_object_size_must_be_three_positive_extents():
    with pytest.raises(MessageValidationError, match=r"size\[z\] must be positive"):
        object_views_to_msg(1, "a", "", 1.0, 1e-4, (0.1, 0.1, 0.0), example_views())


def test_catalog_round_trips_and_rejects_repeated_ids():
    objects = [object_views_to_msg(i, f"obj{i}", "", 1.0, 1e-4, (0.1, 0.1, 0.1),
                                   example_views() * i)
               for i in (1, 2)]
    catalog = catalog_to_msg(objects, frame_id="box")
    decoded = msg_to_catalog(catalog)
    assert [item["name"] for item in decoded] == ["obj1", "obj2"]
    np.testing.assert_array_equal(decoded[1]["views"], example_views() * 2)
    with pytest.raises(MessageValidationError, match=r"repeated: \[1\]"):
        catalog_to_msg([objects[0], objects[0]])


# ---- plans and dicts ----

def example_plan(metrics: EpisodeMetrics | None = EpisodeMetrics(0.45, 0.8, 1.0, 2, 0.3, 0.7375)):
    return PackingPlan(method="bbox+hm", set_name="easy", seed=7, items=3,
                       placements=[example_placement(3, 0), example_placement(1, 1)],
                       unpacked=[2], skipped=[{"object_id": 2, "reason": "no feasible pose"}],
                       metrics=metrics)


def test_plan_fills_the_plan_packing_response():
    response = deserialize_message(serialize_message(plan_to_response(example_plan())),
                                   PlanPacking.Response)
    assert response.success
    assert "packed 2 of 3" in response.message and "no feasible pose" in response.message
    assert [p.object_id for p in response.placements] == [3, 1]
    assert list(response.unpacked) == [2]
    assert [(s.object_id, s.name, s.reason) for s in response.skipped] == [(2, "", "no feasible pose")]
    assert msg_to_metrics(response.metrics) == example_plan().metrics


def test_an_interrupted_plan_fails_and_keeps_its_placements():
    plan = example_plan()
    plan.interrupted = "worker_node did not answer packing/plan_placement within 3 s"
    response = plan_to_response(plan)
    assert not response.success
    assert response.message.startswith("worker_node did not answer") and "packed 2 of 3" in response.message
    assert [p.object_id for p in response.placements] == [3, 1]


def test_plan_without_metrics_is_rejected():
    with pytest.raises(MessageValidationError, match="has no metrics"):
        plan_to_response(example_plan(metrics=None))


def test_response_to_dict_is_yaml_ready():
    text = yaml.safe_dump(response_to_dict(plan_to_response(example_plan())), sort_keys=False)
    loaded = yaml.safe_load(text)
    assert list(loaded) == ["success", "message", "placements", "metrics", "unpacked", "skipped"]
    assert loaded["placements"][0]["pose"]["position"] == {"x": 0.1, "y": 0.2, "z": 0.05}
    assert loaded["metrics"]["packed"] == 2 and loaded["unpacked"] == [2]


def test_images_are_summarised_on_request():
    heightmap = np.arange(40000, dtype=np.float32).reshape(200, 200) / 1e5
    response = ApplyPlacement.Response(success=True, result=placement_to_msg(example_placement()),
                                       box_heightmap=heightmap_to_image(heightmap))
    summary = response_to_dict(response)["box_heightmap"]
    assert (summary["height"], summary["width"], summary["encoding"]) == (200, 200, "32FC1")
    assert summary["data_bytes"] == 160000 and "data" not in summary
    np.testing.assert_allclose(summary["first_values"], heightmap.ravel()[:8])
    assert summary["max"] == pytest.approx(0.39999)
    full = message_to_dict(response)["box_heightmap"]
    assert len(full["data"]) == 160000


def test_invalid_image_summary_says_why():
    msg = example_image()
    msg.encoding = "bgr8"
    summary = message_to_dict(msg, summarize_images=True)
    assert "accepted encodings" in summary["invalid"] and len(summary["first_bytes"]) == 8


def test_a_plan_holder_names_its_owner_and_differs_per_plan():
    from packing_msgs_py.scene_hold import holder_owner, plan_holder

    first, second = plan_holder("/packing/manager"), plan_holder("/packing/manager")
    assert first != second and holder_owner(first) == holder_owner(second) == "/packing/manager"
    assert holder_owner("someone else") == "someone else"
