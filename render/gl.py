"""Headless OpenGL rasteriser (moderngl on EGL): colour, camera-space depth and ids.

Two passes per frame: a colour pass at ``supersample``× resolution, area-averaged
down (anti-aliasing, as a real lens/sensor does), and a data pass at native
resolution writing, per pixel, the camera-space depth z (metres, 0 = nothing),
the object index, the tag index and |cos| of the incidence angle.

The projection maps camera point (x, y, z) (OpenCV frame) to pixel
u = fx·x/z + cx, v = fy·y/z + cy with the OpenCV convention that pixel centres
are at integer coordinates; image row 0 is the top row.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import moderngl
import numpy as np

_VS = """
#version 330
uniform mat4 P;
uniform mat4 MV;
in vec3 in_pos; in vec3 in_normal; in vec3 in_color; in vec2 in_uv;
out vec3 v_cam; out vec3 v_n; out vec3 v_color; out vec2 v_uv;
void main() {
    vec4 pc = MV * vec4(in_pos, 1.0);
    v_cam = pc.xyz; v_n = mat3(MV) * in_normal; v_color = in_color; v_uv = in_uv;
    gl_Position = P * pc;
}
"""
_FS_COLOR = """
#version 330
uniform bool textured; uniform sampler2D tex; uniform vec3 light; uniform float ambient;
in vec3 v_cam; in vec3 v_n; in vec3 v_color; in vec2 v_uv;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_n);
    if (dot(n, v_cam) > 0.0) n = -n;
    float shade = ambient + (1.0 - ambient) * max(dot(n, -light), 0.0);
    vec3 base = textured ? texture(tex, v_uv).rgb * v_color : v_color;
    f_color = vec4(base * shade, 1.0);
}
"""
# Per-vertex shading for meshes whose normals are constant over each triangle (flat): the same
# picture as _VS/_FS_COLOR (the side facing the camera is constant over a plane), with one
# varying instead of four, which llvmpipe rasterises markedly faster.
_VS_FLAT = """
#version 330
uniform mat4 P; uniform mat4 MV; uniform vec3 light; uniform float ambient;
in vec3 in_pos; in vec3 in_normal; in vec3 in_color;
flat out vec3 v_rgb;
void main() {
    vec4 pc = MV * vec4(in_pos, 1.0);
    vec3 n = normalize(mat3(MV) * in_normal);
    if (dot(n, pc.xyz) > 0.0) n = -n;
    v_rgb = in_color * (ambient + (1.0 - ambient) * max(dot(n, -light), 0.0));
    gl_Position = P * pc;
}
"""
_FS_FLAT = """
#version 330
flat in vec3 v_rgb;
out vec4 f_color;
void main() { f_color = vec4(v_rgb, 1.0); }
"""
_FS_DATA = """
#version 330
uniform float obj_id; uniform float tag_id;
in vec3 v_cam; in vec3 v_n; in vec3 v_color; in vec2 v_uv;
out vec4 f_data;
void main() {
    f_data = vec4(v_cam.z, obj_id, tag_id, abs(dot(normalize(v_n), normalize(v_cam))));
}
"""


def projection(fx, fy, cx, cy, width, height, near=0.05, far=20.0) -> np.ndarray:
    """4x4 GL projection of OpenCV intrinsics (row-major; apply to column vectors)."""
    return np.array([
        [2 * fx / width, 0, 2 * (cx + 0.5) / width - 1, 0],
        [0, 2 * fy / height, 2 * (cy + 0.5) / height - 1, 0],
        [0, 0, (far + near) / (far - near), -2 * far * near / (far - near)],
        [0, 0, 1, 0]], dtype=np.float64)


@dataclass
class Drawable:
    """A mesh uploaded to the GPU with its ids; ``texture`` for tags and textured planes."""
    vao_color: object
    vao_data: object
    obj_id: int
    tag_id: int
    texture: object = None
    T_world_obj: np.ndarray = None
    cull: bool = False      # closed mesh, (b-a)x(c-a) pointing out: back faces are skipped
    mode: int = moderngl.TRIANGLES   # moderngl.LINES: index pairs, drawn in the colour pass only
    flat: bool = False      # shaded per vertex (normals constant over each triangle, no texture)


_CONTEXT = None


def _context():
    """One EGL context per process, reused: creating and destroying many is slow and fragile."""
    global _CONTEXT
    if _CONTEXT is None:
        _CONTEXT = moderngl.create_standalone_context(backend="egl")
    return _CONTEXT


class Rasteriser:
    """Owns the EGL context, programs and framebuffers for one image size."""

    def __init__(self, width, height, supersample=2):
        self.w, self.h, self.ss = int(width), int(height), int(supersample)
        self.ctx = _context()
        self._owned = []
        self.prog_c = self.ctx.program(vertex_shader=_VS, fragment_shader=_FS_COLOR)
        self.prog_f = self.ctx.program(vertex_shader=_VS_FLAT, fragment_shader=_FS_FLAT)
        self.prog_d = self.ctx.program(vertex_shader=_VS, fragment_shader=_FS_DATA)
        sw, sh = self.w * self.ss, self.h * self.ss
        self.fbo_c = self.ctx.framebuffer(color_attachments=[self.ctx.texture((sw, sh), 4)],
                                          depth_attachment=self.ctx.depth_renderbuffer((sw, sh)))
        self.fbo_d = self.ctx.framebuffer(color_attachments=[self.ctx.texture((self.w, self.h), 4, dtype="f4")],
                                          depth_attachment=self.ctx.depth_renderbuffer((self.w, self.h)))
        for fb in (self.fbo_c, self.fbo_d):
            self._owned += list(fb.color_attachments) + [fb.depth_attachment]
        self.items: list[Drawable] = []

    def add_mesh(self, verts, normals, tris, colors, obj_id, tag_id=-1, uv=None, texture_img=None, flat=False):
        """Upload a triangle mesh (object frame, metres); returns its :class:`Drawable`.

        ``flat``: every triangle's three normals are equal (no texture): shade it per vertex."""
        flat = bool(flat) and texture_img is None
        n = len(verts)
        uv = np.zeros((n, 2)) if uv is None else np.asarray(uv, float)
        data = np.hstack([verts, normals, colors, uv]).astype("f4")
        vbo = self.ctx.buffer(data.tobytes())
        ibo = self.ctx.buffer(np.asarray(tris, "i4").tobytes())
        self._owned += [vbo, ibo]
        fmt = (vbo, "3f 3f 3f 2f", "in_pos", "in_normal", "in_color", "in_uv")
        vc = self.ctx.vertex_array(self.prog_f if flat else self.prog_c, [fmt], ibo, skip_errors=True)
        vd = self.ctx.vertex_array(self.prog_d, [fmt], ibo, skip_errors=True)
        tex = None
        if texture_img is not None:
            img = np.ascontiguousarray(texture_img)
            comps = 1 if img.ndim == 2 else img.shape[2]
            tex = self.ctx.texture((img.shape[1], img.shape[0]), comps, img.tobytes())
            if comps == 1:
                tex.swizzle = "RRR1"
            tex.build_mipmaps()
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            tex.anisotropy = 16.0
            tex.repeat_x = tex.repeat_y = False
        d = Drawable(vc, vd, int(obj_id), int(tag_id), tex, np.eye(4), flat=flat)
        self.items.append(d)
        return d

    def render(self, T_cam_world, K, light_cam=(0.3, 0.5, 1.0), ambient=0.35, background=(0.08, 0.08, 0.09),
               passes=("color", "data"), region=None):
        """Draw every item; returns (rgb HxWx3 uint8, data HxWx4 float32: z, obj, tag, cos).

        ``background``: the colour pass's clear colour (RGB 0..1); ``passes``: the passes to run
        (one left out returns None in its place); ``region``: ``(x0, y0, x1, y1)`` image pixels
        (x1, y1 exclusive, inside the image): only that window is cleared, drawn and read back, and
        the colour image returned is that window's (the same pixels as the whole picture's there;
        colour pass only)."""
        P = projection(K[0, 0], K[1, 1], K[0, 2], K[1, 2], self.w, self.h)
        L = np.asarray(light_cam, float)
        L = L / np.linalg.norm(L)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        for prog in (self.prog_c, self.prog_f, self.prog_d):
            prog["P"].write(P.T.astype("f4").tobytes())
        for prog in (self.prog_c, self.prog_f):
            prog["light"].value = tuple(L)
            prog["ambient"].value = float(ambient)
        rgb = data = None
        if "color" in passes:
            rgb = self._color_pass(T_cam_world, background, region)
        if "data" in passes:
            data = self._data_pass(T_cam_world)
        return rgb, data

    def _color_pass(self, T_cam_world, background, region=None):
        ss = self.ss
        x0, y0, x1, y1 = (0, 0, self.w, self.h) if region is None else (int(v) for v in region)
        win = (x0 * ss, y0 * ss, (x1 - x0) * ss, (y1 - y0) * ss)      # GL rows are image rows (see projection)
        self.fbo_c.use()
        self.fbo_c.scissor = None if region is None else win
        self.fbo_c.clear(*background, 1.0, depth=1.0, viewport=None if region is None else win)
        lines = any(it.mode == moderngl.LINES for it in self.items)
        for it in self.items:
            self._faces(it, T_cam_world)
            # with lines in the picture, surfaces are pushed back a little so that lines on them win
            self.ctx.polygon_offset = (1.0, 1.0) if lines and it.mode == moderngl.TRIANGLES else (0.0, 0.0)
            MV = (T_cam_world @ it.T_world_obj).T.astype("f4").tobytes()
            if it.flat:
                self.prog_f["MV"].write(MV)
                it.vao_color.render(it.mode)
                continue
            self.prog_c["MV"].write(MV)
            self.prog_c["textured"].value = it.texture is not None
            if it.texture is not None:
                it.texture.use(0)
                self.prog_c["tex"].value = 0
            it.vao_color.render(it.mode)
        self.ctx.polygon_offset = (0.0, 0.0)
        big = np.frombuffer(self.fbo_c.read(viewport=win, components=3), np.uint8).reshape(win[3], win[2], 3)
        self.fbo_c.scissor = None
        self.ctx.disable(moderngl.CULL_FACE)
        return cv2.resize(big, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA) if ss > 1 else big.copy()

    def _data_pass(self, T_cam_world):
        self.fbo_d.use()
        self.fbo_d.clear(0.0, -1.0, -1.0, 0.0, depth=1.0)
        for it in self.items:
            if it.mode != moderngl.TRIANGLES:
                continue
            self._faces(it, T_cam_world)
            self.prog_d["MV"].write((T_cam_world @ it.T_world_obj).T.astype("f4").tobytes())
            self.prog_d["obj_id"].value = float(it.obj_id)
            self.prog_d["tag_id"].value = float(it.tag_id)
            it.vao_data.render(moderngl.TRIANGLES)
        data = np.frombuffer(self.fbo_d.read(components=4, dtype="f4"), np.float32).reshape(self.h, self.w, 4)
        self.ctx.disable(moderngl.CULL_FACE)
        return data.copy()

    def _faces(self, it, T_cam_world):
        """Back-face culling for a ``cull`` item: its outward side winds clockwise on screen here
        (rows are read bottom-up), the other way round under a mirroring transform."""
        if not it.cull or it.mode != moderngl.TRIANGLES:
            self.ctx.disable(moderngl.CULL_FACE)
            return
        self.ctx.enable(moderngl.CULL_FACE)
        det = np.linalg.det((T_cam_world @ it.T_world_obj)[:3, :3])
        self.ctx.front_face = "cw" if det > 0 else "ccw"

    def release(self):
        """Free this rasteriser's GL objects (the shared context stays; safe to call twice)."""
        if self.ctx is None:
            return
        for it in self.items:
            for o in (it.vao_color, it.vao_data, it.texture):
                if o is not None:
                    o.release()
        for o in self._owned + [self.fbo_c, self.fbo_d, self.prog_c, self.prog_f, self.prog_d]:
            o.release()
        self.items, self.ctx = [], None
