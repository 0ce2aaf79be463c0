"""Reconstruction on a Dask cluster (tlfr.distributed) and the tile functions beneath it: the
images are the serial reconstruction's bit for bit, a task whose worker dies is done again,
bad inputs and options are refused naming the file or the option."""

import os
import pickle

import numpy as np
import pytest
from distributed import Client, LocalCluster

import tlfr
from tlfr import distributed as td

WIDTH, HEIGHT, SPP = 64, 48, 4
TILE = 16
OPTIONS = [dict(rps=8), dict(rps=4, seed=5, box_blend=False)]


@pytest.fixture(scope="module")
def buffers(tmp_path_factory):
    """Three frames of a moving, defocused scene as indexed .tlfr files."""
    folder = tmp_path_factory.mktemp("frames")
    paths = []
    for seed in range(3):
        buffer = tlfr.render("dof_motion_toys", spp=SPP, width=WIDTH, height=HEIGHT, seed=seed)
        path = folder / f"frame{seed}.tlfr"
        buffer.save(path, index_tile=TILE)
        paths.append(path)
    return paths


@pytest.fixture(scope="module")
def client():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        with Client(cluster, set_as_default=False) as c:
            yield c


def serial(path, **options):
    return tlfr.reconstruct(tlfr.load(path), **options)


def test_without_a_client_a_local_cluster_reconstructs_the_frames(buffers, tmp_path):
    # First in the file, before the module's client exists: client=None starts a cluster.
    outputs = [tmp_path / f"f{i}.pfm" for i in range(2)]
    records = td.reconstruct_frames(buffers[:2], outputs, rps=4)
    for path, output in zip(buffers, outputs):
        assert np.array_equal(tlfr.read_image(output), serial(path, rps=4))
    assert [r["frame"] for r in records] == [0, 1]


def test_without_a_client_the_default_client_is_used(client, buffers, tmp_path):
    with Client(client.scheduler.address):
        records = td.reconstruct_frames(buffers[:1], [tmp_path / "f.exr"], rps=4)
    assert records[0]["worker"] in client.scheduler_info()["workers"]


@pytest.mark.parametrize("options", OPTIONS)
def test_frames_are_the_serial_images_bit_for_bit(client, buffers, tmp_path, options):
    outputs = [tmp_path / f"f{i}.{ext}" for i, ext in enumerate(["exr", "pfm", "exr"])]
    records = td.reconstruct_frames(buffers, outputs, client, stats=True, **options)
    workers = set(client.scheduler_info()["workers"])
    for i, (path, output, record) in enumerate(zip(buffers, outputs, records)):
        assert np.array_equal(tlfr.read_image(output), serial(path, **options))
        assert (record["task"], record["frame"], record["output"]) == ("frame", i, str(output))
        assert record["worker"] in workers and record["seconds"] > 0 <= record["cpu_seconds"]
        assert record["samples_read"] == WIDTH * HEIGHT * SPP
        assert record["stats"]["queries"] == WIDTH * HEIGHT * options["rps"]


@pytest.mark.parametrize("options", OPTIONS)
def test_tiles_give_the_serial_image_bit_for_bit(client, buffers, tmp_path, options):
    output = tmp_path / "tiled.exr"
    records = td.reconstruct_tiled(buffers[0], output, client, tile=TILE, **options)
    assert np.array_equal(tlfr.read_image(output), serial(buffers[0], **options))
    tasks = [r["task"] for r in records]
    tiles = (WIDTH // TILE) * (HEIGHT // TILE)
    assert tasks == ["plan"] + ["tile"] * tiles + ["assemble"]
    assert records[0]["samples_read"] == WIDTH * HEIGHT * SPP
    windows = [r["window"] for r in records if r["task"] == "tile"]
    assert windows == tlfr.plan_tiles(buffers[0], TILE).tiles
    read = [r["samples_read"] for r in records if r["task"] == "tile"]
    # The corner tiles read their pixels and guard band alone (28 px around 16 px here).
    assert min(read) < WIDTH * HEIGHT * SPP * 2 // 3 and max(read) <= WIDTH * HEIGHT * SPP


def test_plans_and_parts_pickle_and_assemble_in_any_order(buffers):
    plan = pickle.loads(pickle.dumps(tlfr.plan_tiles(buffers[1], TILE)))
    assert len(plan) == 12 and plan.window == (0, 0, WIDTH, HEIGHT)
    assert plan.to_json() == tlfr.TilePlan.from_json(plan.to_json()).to_json()
    parts = [tlfr.reconstruct_tile(buffers[1], plan, i, rps=8) for i in range(len(plan))]
    parts = [pickle.loads(pickle.dumps(part)) for part in reversed(parts)]
    image = tlfr.assemble_tiles(plan, parts, rps=8)
    assert np.array_equal(image, serial(buffers[1], rps=8))
    by_window = tlfr.reconstruct_tile(buffers[1], plan, plan.tiles[3], rps=8)
    assert by_window.tile == parts[-4].tile == plan.tiles[3]
    swapped = parts[:-4] + [by_window] + parts[-3:]
    assert np.array_equal(tlfr.assemble_tiles(plan, swapped, rps=8), image)
    with pytest.raises(IndexError, match="the plan has 12 tiles"):
        tlfr.reconstruct_tile(buffers[1], plan, 12)
    with pytest.raises(ValueError, match="missing"):
        tlfr.assemble_tiles(plan, parts[1:], rps=8)
    with pytest.raises(ValueError, match="not an encoded tile part"):
        tlfr.TilePart.from_bytes(parts[0].to_bytes()[:-1])


def _crash_first_call(marker, name):
    """On a worker: the first call of tlfr.distributed's `name` in the whole cluster (the one
    that creates `marker`) ends the worker's process."""
    original = getattr(td, name)

    def crashing(*args, **kwargs):
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
        except FileExistsError:
            return original(*args, **kwargs)
        os._exit(1)

    crashing.original = original
    setattr(td, name, crashing)


def _restore(name):
    setattr(td, name, getattr(getattr(td, name), "original", getattr(td, name)))


@pytest.mark.parametrize("name", ["_reconstruct_frame", "_tile_part"])
def test_a_task_whose_worker_died_is_done_again(client, buffers, tmp_path, name):
    marker = str(tmp_path / "crashed")
    client.run(_crash_first_call, marker, name)
    try:
        if name == "_reconstruct_frame":
            outputs = [tmp_path / f"f{i}.exr" for i in range(3)]
            td.reconstruct_frames(buffers, outputs, client, rps=4)
            images = [(tlfr.read_image(o), serial(p, rps=4)) for p, o in zip(buffers, outputs)]
        else:
            output = tmp_path / "tiled.exr"
            td.reconstruct_tiled(buffers[2], output, client, tile=TILE, rps=4)
            images = [(tlfr.read_image(output), serial(buffers[2], rps=4))]
    finally:
        client.run(_restore, name)
        client.wait_for_workers(2)
    assert os.path.exists(marker), "no worker died"
    for image, expected in images:
        assert np.array_equal(image, expected)


def test_a_bad_input_is_reported_with_its_file(client, buffers, tmp_path):
    missing = tmp_path / "missing.tlfr"
    with pytest.raises(FileNotFoundError, match=r"frame 1.*missing\.tlfr"):
        td.reconstruct_frames([buffers[0], missing], [tmp_path / "a.exr", tmp_path / "b.exr"],
                              client, retries=0, rps=4)
    corrupt = tmp_path / "corrupt.tlfr"
    data = bytearray(buffers[0].read_bytes())
    corrupt.write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(ValueError, match=r"corrupt\.tlfr"):
        td.reconstruct_frames([corrupt], [tmp_path / "c.exr"], client, retries=0, rps=4)
    with pytest.raises(ValueError, match=r"tile plan.*corrupt\.tlfr"):
        td.reconstruct_tiled(corrupt, tmp_path / "c.exr", client, tile=TILE, retries=0)
    with pytest.raises(FileNotFoundError, match=r"missing\.tlfr"):
        td.reconstruct_tiled(missing, tmp_path / "m.exr", client, tile=TILE, retries=0)
    assert not (tmp_path / "c.exr").exists()
    nowhere = tmp_path / "no such folder" / "out.exr"
    with pytest.raises(FileNotFoundError, match="no such folder"):
        td.reconstruct_tiled(buffers[0], nowhere, client, tile=TILE, retries=0)
    with pytest.raises(FileNotFoundError, match=r"frame 0.*no such folder"):
        td.reconstruct_frames(buffers[:1], [nowhere], client, retries=0)


@pytest.mark.parametrize("options, message", [
    (dict(method="box"), "tile by tile with a box or tent filter"),
    (dict(focus_distance=2.0), "tile by tile with refocusing"),
    (dict(device="gpu"), "tile by tile on a GPU"),
    (dict(denoise="oidn"), "tile by tile with denoise"),
])
def test_options_that_do_not_hold_tile_by_tile_are_refused(buffers, tmp_path, options, message):
    with pytest.raises(ValueError, match=message):
        td.reconstruct_tiled(buffers[0], tmp_path / "out.exr", tile=TILE, **options)
    assert not (tmp_path / "out.exr").exists()


def test_bad_arguments_are_refused_before_any_task(buffers, tmp_path):
    with pytest.raises(TypeError, match="rsp"):
        td.reconstruct_frames(buffers[:1], [tmp_path / "a.exr"], rsp=4)
    with pytest.raises(ValueError, match="unknown image extension"):
        td.reconstruct_tiled(buffers[0], tmp_path / "a.jpg")
    with pytest.raises(ValueError, match="unknown image extension"):
        td.reconstruct_frames(buffers[:1], [buffers[1]])
    with pytest.raises(ValueError, match="written by two frames"):
        td.reconstruct_frames(buffers[:2], [tmp_path / "a.exr"] * 2)
    with pytest.raises(ValueError, match="2 inputs but 1 outputs"):
        td.reconstruct_frames(buffers[:2], [tmp_path / "a.exr"])
