from specdepth.scene import catalog


def test_splits_never_overlap_and_have_the_required_kinds():
    train, held = set(catalog.shapes_in("train")), set(catalog.shapes_in("heldout"))
    assert not train & held
    assert {"cube", "uv_sphere", "ico_sphere", "cylinder", "cone", "torus", "monkey"} <= train
    assert len(train) >= 9
    assert {"mug", "bottle", "bowl", "capsule"} <= held
    tex_train, tex_held = set(catalog.skimage_textures_in("train")), set(catalog.skimage_textures_in("heldout"))
    assert tex_train and tex_held and not tex_train & tex_held


def test_texture_and_environment_kinds():
    assert {"noise", "voronoi", "wood", "marble", "brick", "checker", "wave", "plain"} <= set(catalog.PROCEDURAL)
    assert "image" in catalog.TEXTURE_KINDS
    assert {"sky", "studio", "emitters", "hdri"} <= set(catalog.ENVIRONMENT_KINDS)
    for shape in catalog.SHAPES.values():
        assert max(shape.base_dims) == 1


def test_importing_the_scene_package_does_not_need_blender():
    import subprocess
    import sys

    code = "import sys, specdepth.scene; assert 'bpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
