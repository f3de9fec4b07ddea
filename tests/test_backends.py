"""The particle backends' one table (workflow/scene/backends.py), read by the schema, the pre-launch
checks, the checkpoints and the coupler (issue 24)."""

from __future__ import annotations

import typing

import pytest

from adapters.base import ParticleParticipant
from workflow import prelaunch
from workflow.checkpoint import contents
from workflow.coupler import _particle_participant
from workflow.scene import load_scene
from workflow.scene.backends import BACKENDS, participant_class
from workflow.scene.models import DEMSpec


def test_the_schema_takes_the_table_s_backends_and_no_other():
    assert typing.get_args(DEMSpec.model_fields["backend"].annotation) == tuple(BACKENDS) == ("prescribed", "yade")
    assert DEMSpec.model_fields["backend"].description == "prescribed or yade"


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_each_backend_names_a_participant_the_coupler_builds_from_a_scene(name):
    backend = BACKENDS[name]
    cls = participant_class(backend)
    assert issubclass(cls, ParticleParticipant) and cls.for_scene is not ParticleParticipant.for_scene
    scene = load_scene({"prescribed": "fixed-sphere-re20", "yade": "tencate-e4"}[name])
    assert scene.dem.backend == name and scene.dem.moves_particles == backend.moves_particles
    assert type(_particle_participant(scene, scene.derived)) is cls


def test_sockets_and_checkpoint_files_come_from_the_table(tmp_path):
    yade = load_scene("tencate-e4")
    assert [path.name for _, path in prelaunch.socket_paths(yade, tmp_path)] == ["entrain.sock", "yade.sock"]
    assert [who for who, _ in prelaunch.socket_paths(yade, tmp_path)] == ["the fluid's", "YADE's"]
    assert [path.name for _, path in prelaunch.socket_paths(load_scene("fixed-sphere-re20"), tmp_path)] == [
        "entrain.sock"]
    assert contents.YADE_SCENE in BACKENDS["yade"].checkpoint_files and not BACKENDS["prescribed"].checkpoint_files
