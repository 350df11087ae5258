# Builds and renders the Blender fixture of tests/data/blender (issue 18).
#
# An animated scene made with Blender's Python API and rendered headless by
# Cycles on the CPU, as a Blender user would hand it to tgpt: multilayer
# OpenEXR frames with the Combined, Vector, Normal, Depth and Denoising
# Albedo/Normal passes, under the view layer "ViewLayer".
#
#   blender -b --factory-startup -P scripts/blender_fixture.py -- OUT_DIR
#
# writes OUT_DIR/noisy/frame_0001.exr ... frame_0012.exr (8 samples per
# pixel, animated seed, every pass; Combined and albedo in half float, while
# Blender keeps Vector, Normal and Depth in float) and
# OUT_DIR/reference/frame_0001.exr ... (4096 samples per pixel, Combined
# only). Made with Debian 12's blender 3.4.1 (Cycles, CPU); about six
# minutes on two cores, nearly all of it the reference. The committed frames are what this script wrote;
# tests read them and never need Blender.
#
# The scene: a floor and a back wall (diffuse), a glossy metal sphere moving
# across the floor, a diffuse red box turning on its axis, one area light
# above, a dim grey world, and a camera that pans and dollies slowly. The
# sphere also rises, so the motion has a vertical part that tests can see.
import math
import os
import sys

import bpy

WIDTH, HEIGHT = 96, 72
FRAMES = 12
NOISY_SAMPLES = 8
REFERENCE_SAMPLES = 4096


def material(name, color, metallic=0.0, roughness=0.5):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    bsdf = m.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    return m


def add(obj, mat):
    obj.data.materials.append(mat)
    return obj


def build_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES

    bpy.ops.mesh.primitive_plane_add(size=20, location=(0, 0, 0))
    add(bpy.context.object, material("floor", (0.6, 0.6, 0.55), roughness=0.6))
    bpy.ops.mesh.primitive_plane_add(size=20, location=(0, 4, 5), rotation=(math.pi / 2, 0, 0))
    add(bpy.context.object, material("wall", (0.5, 0.55, 0.7), roughness=0.9))

    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.8, location=(-1.8, 0.5, 0.8), segments=48, ring_count=24)
    sphere = add(bpy.context.object, material("metal", (0.9, 0.8, 0.6), metallic=1.0, roughness=0.25))
    bpy.ops.object.shade_smooth()
    sphere.keyframe_insert("location", frame=1)
    sphere.location = (1.2, 0.2, 2.0)
    sphere.keyframe_insert("location", frame=FRAMES)

    bpy.ops.mesh.primitive_cube_add(size=1.2, location=(1.6, 1.5, 0.6))
    box = add(bpy.context.object, material("box", (0.7, 0.15, 0.1), roughness=0.7))
    box.keyframe_insert("rotation_euler", frame=1)
    box.rotation_euler = (0, 0, math.radians(40))
    box.keyframe_insert("rotation_euler", frame=FRAMES)

    bpy.ops.object.light_add(type="AREA", location=(0, -0.5, 4.5))
    light = bpy.context.object
    light.data.energy = 400
    light.data.size = 1.5

    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.05, 0.05, 0.06, 1)
    scene.world = world

    bpy.ops.object.camera_add(location=(0.5, -7.5, 2.6), rotation=(math.radians(75), 0, math.radians(4)))
    camera = bpy.context.object
    scene.camera = camera
    camera.keyframe_insert("location", frame=1)
    camera.keyframe_insert("rotation_euler", frame=1)
    camera.location = (-0.2, -6.8, 2.4)
    camera.rotation_euler = (math.radians(76), 0, math.radians(-3))
    camera.keyframe_insert("location", frame=FRAMES)
    camera.keyframe_insert("rotation_euler", frame=FRAMES)

    # Linear motion, so the Vector pass (a per-frame derivative) is exact.
    for obj in (sphere, box, camera):
        for curve in obj.animation_data.action.fcurves:
            for point in curve.keyframe_points:
                point.interpolation = "LINEAR"
    return scene


def configure(scene, samples, all_passes, half):
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.use_animated_seed = True
    scene.cycles.seed = 1
    scene.render.use_motion_blur = False  # Cycles writes Vector only without it
    scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    scene.render.image_settings.color_depth = "16" if half else "32"
    scene.render.image_settings.exr_codec = "ZIP"
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    layer = scene.view_layers[0]
    layer.use_pass_vector = all_passes
    layer.use_pass_normal = all_passes
    layer.use_pass_z = all_passes
    layer.cycles.denoising_store_passes = all_passes


def main():
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(args) != 1:
        sys.exit("usage: blender -b --factory-startup -P scripts/blender_fixture.py -- OUT_DIR")
    out = os.path.abspath(args[0])
    scene = build_scene()
    for name, samples, all_passes, half in (("noisy", NOISY_SAMPLES, True, True),
                                            ("reference", REFERENCE_SAMPLES, False, True)):
        configure(scene, samples, all_passes, half)
        scene.render.filepath = os.path.join(out, name, "frame_####")
        bpy.ops.render.render(animation=True)


main()
