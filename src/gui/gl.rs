//! The 3D view on the GPU: two small shader programs (shaded triangles; lines and points),
//! vertex buffers uploaded once per change of the scene, and the egui paint callback that
//! draws a [`Frame`] with a depth buffer. Per frame only uniforms change.
//!
//! The window must be created with a depth buffer (`NativeOptions::depth_buffer`, see
//! [`DEPTH_BITS`]); without one the view is drawn in painter's order.

use super::scene::{LineVertex, MoveKind, PathGeometry, ShadedMesh, StockGeometry};
use eframe::egui_glow;
use eframe::glow::{self, HasContext};
use glam::Mat4;
use std::ops::Range;
use std::sync::{Arc, Mutex};

/// Depth-buffer bits to ask the window for.
pub const DEPTH_BITS: u8 = 24;

/// A piece of the scene with the revision it was built from: the GPU copy is replaced
/// when the revision changes.
pub type Versioned<T> = (u64, Arc<T>);

/// Everything one frame draws: matrices, the scene pieces to show, and the per-frame
/// state (playback, selection, tool position) that reaches the shaders as uniforms.
#[derive(Clone, Default)]
pub struct Frame {
    /// Work to clip coordinates.
    pub view_projection: Mat4,
    /// Work to view coordinates (for the normals).
    pub view: Mat4,
    /// Points per millimetre on screen (dash lengths are kept in points).
    pub points_per_mm: f32,
    pub model: Option<Versioned<ShadedMesh>>,
    pub stock: Option<Versioned<StockGeometry>>,
    pub path: Option<Versioned<PathGeometry>>,
    /// Vertex ranges of the path to draw, by [`MoveKind::index`].
    pub path_ranges: [Vec<Range<u32>>; 3],
    /// Moves with a higher ordinal than this are after the playback position.
    pub playback: f32,
    /// Moves after the playback position are hidden (else dimmed).
    pub hide_after_playback: bool,
    /// The selected move's line pairs.
    pub highlight: Option<Versioned<Vec<LineVertex>>>,
    pub markers: Option<Versioned<Vec<LineVertex>>>,
    /// Placement of the unit cutter glyph (see `scene::unit_cylinder`).
    pub tool: Option<Mat4>,
}

/// The view's background (cleared inside the view's clip rectangle).
const BACKGROUND: [f32; 4] = [24.0 / 255.0, 24.0 / 255.0, 24.0 / 255.0, 1.0];
/// Model colour.
const MODEL_COLOR: [f32; 4] = [0.72, 0.74, 0.78, 1.0];
/// Shaded stock colour.
const STOCK_COLOR: [f32; 4] = [0.80, 0.62, 0.38, 1.0];
/// Cutter glyph colour.
const TOOL_COLOR: [f32; 4] = [0.95, 0.75, 0.20, 1.0];
/// Dash period of rapids on screen (points).
const DASH_POINTS: f32 = 8.0;
/// Marker diameter (pixels).
const MARKER_SIZE: f32 = 7.0;
/// Lines are drawn this much nearer in depth so a path on a surface is not hidden by it.
const LINE_DEPTH_BIAS: f32 = 2e-3;

/// The GPU side of one view: programs and buffers, made on the first paint.
#[derive(Default)]
pub struct Renderer {
    programs: Option<Programs>,
    /// Why the view cannot draw (shaders or buffers refused); it then draws nothing more.
    error: Option<String>,
    model: Slot,
    stock: Slot,
    path: Slot,
    highlight: Slot,
    markers: Slot,
    tool: Slot,
}

/// A vertex buffer and the revision of the data in it.
#[derive(Default)]
struct Slot {
    buffer: Option<Buffer>,
    revision: u64,
}

struct Buffer {
    vao: glow::VertexArray,
    vbo: glow::Buffer,
    /// Triangle indices, for meshes.
    ebo: Option<glow::Buffer>,
}

struct Programs {
    mesh: Program,
    /// Lines without dashes or hidden parts: no fragment is discarded, so the depth test
    /// runs before the shader.
    solid: Program,
    /// Lines and points that discard fragments: dashes, hidden playback, round points.
    cut: Program,
    /// OpenGL ES (no `PROGRAM_POINT_SIZE` switch there).
    embedded: bool,
}

struct Program {
    program: glow::Program,
    uniforms: std::collections::HashMap<&'static str, glow::UniformLocation>,
}

impl Program {
    fn set_mat4(&self, gl: &glow::Context, name: &str, m: &Mat4) {
        unsafe { gl.uniform_matrix_4_f32_slice(self.uniforms.get(name), false, &m.to_cols_array()) }
    }
    fn set_f32(&self, gl: &glow::Context, name: &str, v: f32) {
        unsafe { gl.uniform_1_f32(self.uniforms.get(name), v) }
    }
    fn set_vec4(&self, gl: &glow::Context, name: &str, v: [f32; 4]) {
        unsafe { gl.uniform_4_f32(self.uniforms.get(name), v[0], v[1], v[2], v[3]) }
    }
}

const MESH_VERTEX: &str = r#"
uniform mat4 u_mvp;
uniform mat4 u_view;
uniform mat4 u_model;
in vec3 a_pos;
out vec3 v_view_pos;
void main() {
    vec4 p = u_model * vec4(a_pos, 1.0);
    gl_Position = u_mvp * p;
    v_view_pos = (u_view * p).xyz;
}
"#;

// The face normal from the screen-space derivatives of the view position: flat shading
// with shared vertices.
const MESH_FRAGMENT: &str = r#"
uniform vec4 u_color;
in vec3 v_view_pos;
out vec4 out_color;
void main() {
    vec3 n = normalize(cross(dFdx(v_view_pos), dFdy(v_view_pos)));
    float lambert = abs(dot(n, normalize(vec3(0.35, 0.45, 1.0))));
    out_color = vec4(u_color.rgb * (0.25 + 0.75 * lambert), 1.0);
}
"#;

const LINE_VERTEX: &str = r#"
uniform mat4 u_mvp;
uniform float u_bias;
uniform float u_point_size;
in vec3 a_pos;
in float a_dist;
in float a_ordinal;
in vec4 a_color;
out vec4 v_color;
out float v_dist;
out float v_ordinal;
void main() {
    gl_Position = u_mvp * vec4(a_pos, 1.0);
    gl_Position.z -= u_bias;
    v_color = a_color;
    v_dist = a_dist;
    v_ordinal = a_ordinal;
    gl_PointSize = u_point_size;
}
"#;

// The playback cut-off is tested per fragment: a simplified line standing for many moves
// is cut where the ordinal interpolated along it passes the playback position.
const LINE_FRAGMENT: &str = r#"
uniform float u_dash;
uniform float u_round;
uniform float u_playback;
uniform float u_hide_after;
in vec4 v_color;
in float v_dist;
in float v_ordinal;
out vec4 out_color;
void main() {
    vec4 color = v_color;
    if (v_ordinal > u_playback + 0.5) {
        color = vec4(v_color.rgb * 0.3 + 0.08, 1.0);
    }
#ifdef CUTS
    if (u_dash > 0.0 && fract(v_dist / u_dash) > 0.55) {
        discard;
    }
    if (u_hide_after > 0.5 && v_ordinal > u_playback + 0.5) {
        discard;
    }
    if (u_round > 0.5 && length(gl_PointCoord - vec2(0.5)) > 0.5) {
        discard;
    }
#endif
    out_color = color;
}
"#;

const MESH_ATTRIBUTES: &[&str] = &["a_pos"];
const LINE_ATTRIBUTES: &[&str] = &["a_pos", "a_dist", "a_ordinal", "a_color"];
const LINE_UNIFORMS: &[&str] = &[
    "u_mvp",
    "u_playback",
    "u_hide_after",
    "u_bias",
    "u_point_size",
    "u_dash",
    "u_round",
];

/// The bytes of a slice of plain vertex structs.
fn vertex_bytes<T: Copy>(v: &[T]) -> &[u8] {
    // SAFETY: only used with `LineVertex` (a `repr(C)` struct of f32 and u8 fields without
    // padding), `[f32; 3]` and `u32`; any byte pattern of them may be read.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) }
}

unsafe fn compile(
    gl: &glow::Context,
    header: &str,
    sources: [(u32, &str); 2],
    attributes: &[&str],
    uniforms: &[&'static str],
) -> Result<Program, String> {
    unsafe {
        let program = gl.create_program()?;
        let mut shaders = Vec::new();
        for (kind, source) in sources {
            let shader = gl.create_shader(kind)?;
            gl.shader_source(shader, &format!("{header}{source}"));
            gl.compile_shader(shader);
            if !gl.get_shader_compile_status(shader) {
                return Err(gl.get_shader_info_log(shader));
            }
            gl.attach_shader(program, shader);
            shaders.push(shader);
        }
        for (i, name) in attributes.iter().enumerate() {
            gl.bind_attrib_location(program, i as u32, name);
        }
        gl.link_program(program);
        if !gl.get_program_link_status(program) {
            return Err(gl.get_program_info_log(program));
        }
        for s in shaders {
            gl.detach_shader(program, s);
            gl.delete_shader(s);
        }
        let uniforms = uniforms
            .iter()
            .filter_map(|&u| gl.get_uniform_location(program, u).map(|l| (u, l)))
            .collect();
        Ok(Program { program, uniforms })
    }
}

impl Programs {
    unsafe fn new(gl: &glow::Context) -> Result<Programs, String> {
        let version = egui_glow::ShaderVersion::get(gl);
        if !version.is_new_shader_interface() {
            return Err(format!(
                "the 3D view needs GLSL 1.40 or ES 3.00, not {version:?}"
            ));
        }
        let header = format!(
            "{}{}",
            version.version_declaration(),
            if version.is_embedded() {
                "precision highp float;\n"
            } else {
                ""
            }
        );
        unsafe {
            Ok(Programs {
                mesh: compile(
                    gl,
                    &header,
                    [
                        (glow::VERTEX_SHADER, MESH_VERTEX),
                        (glow::FRAGMENT_SHADER, MESH_FRAGMENT),
                    ],
                    MESH_ATTRIBUTES,
                    &["u_mvp", "u_view", "u_model", "u_color"],
                )?,
                solid: compile(
                    gl,
                    &header,
                    [
                        (glow::VERTEX_SHADER, LINE_VERTEX),
                        (glow::FRAGMENT_SHADER, LINE_FRAGMENT),
                    ],
                    LINE_ATTRIBUTES,
                    LINE_UNIFORMS,
                )?,
                cut: compile(
                    gl,
                    &format!("{header}#define CUTS\n"),
                    [
                        (glow::VERTEX_SHADER, LINE_VERTEX),
                        (glow::FRAGMENT_SHADER, LINE_FRAGMENT),
                    ],
                    LINE_ATTRIBUTES,
                    LINE_UNIFORMS,
                )?,
                embedded: version.is_embedded(),
            })
        }
    }
}

/// How a buffer's vertices are laid out.
#[derive(Clone, Copy)]
enum Layout {
    Mesh,
    Line,
}

impl Slot {
    /// Uploads `vertices` unless the slot already holds `revision`; returns the buffer, or
    /// why it could not be made.
    fn sync<T: Copy>(
        &mut self,
        gl: &glow::Context,
        revision: u64,
        vertices: &[T],
        indices: Option<&[u32]>,
        layout: Layout,
    ) -> Result<&Buffer, String> {
        if self.buffer.is_none() || self.revision != revision {
            self.release(gl);
            self.buffer = Some(unsafe { upload(gl, vertex_bytes(vertices), indices, layout) }?);
            self.revision = revision;
        }
        self.buffer.as_ref().ok_or_else(String::new)
    }

    fn release(&mut self, gl: &glow::Context) {
        if let Some(b) = self.buffer.take() {
            unsafe {
                gl.delete_vertex_array(b.vao);
                gl.delete_buffer(b.vbo);
                if let Some(ebo) = b.ebo {
                    gl.delete_buffer(ebo);
                }
            }
        }
    }
}

unsafe fn upload(
    gl: &glow::Context,
    bytes: &[u8],
    indices: Option<&[u32]>,
    layout: Layout,
) -> Result<Buffer, String> {
    unsafe {
        let vao = gl.create_vertex_array()?;
        let vbo = gl.create_buffer()?;
        gl.bind_vertex_array(Some(vao));
        gl.bind_buffer(glow::ARRAY_BUFFER, Some(vbo));
        gl.buffer_data_u8_slice(glow::ARRAY_BUFFER, bytes, glow::STATIC_DRAW);
        let ebo = match indices {
            Some(indices) => {
                let ebo = gl.create_buffer()?;
                gl.bind_buffer(glow::ELEMENT_ARRAY_BUFFER, Some(ebo));
                gl.buffer_data_u8_slice(
                    glow::ELEMENT_ARRAY_BUFFER,
                    vertex_bytes(indices),
                    glow::STATIC_DRAW,
                );
                Some(ebo)
            }
            None => None,
        };
        match layout {
            Layout::Mesh => {
                gl.enable_vertex_attrib_array(0);
                gl.vertex_attrib_pointer_f32(0, 3, glow::FLOAT, false, 12, 0);
            }
            Layout::Line => {
                let stride = std::mem::size_of::<LineVertex>() as i32;
                gl.enable_vertex_attrib_array(0);
                gl.vertex_attrib_pointer_f32(0, 3, glow::FLOAT, false, stride, 0);
                gl.enable_vertex_attrib_array(1);
                gl.vertex_attrib_pointer_f32(1, 1, glow::FLOAT, false, stride, 12);
                gl.enable_vertex_attrib_array(2);
                gl.vertex_attrib_pointer_f32(2, 1, glow::FLOAT, false, stride, 16);
                gl.enable_vertex_attrib_array(3);
                gl.vertex_attrib_pointer_f32(3, 4, glow::UNSIGNED_BYTE, true, stride, 20);
            }
        }
        gl.bind_vertex_array(None);
        gl.bind_buffer(glow::ARRAY_BUFFER, None);
        Ok(Buffer { vao, vbo, ebo })
    }
}

fn draw(gl: &glow::Context, buffer: &Buffer, mode: u32, range: Range<u32>) {
    if range.is_empty() {
        return;
    }
    unsafe {
        gl.bind_vertex_array(Some(buffer.vao));
        gl.draw_arrays(mode, range.start as i32, range.len() as i32);
    }
}

impl Renderer {
    /// A paint callback drawing `frame` with `renderer`.
    pub fn callback(renderer: Arc<Mutex<Renderer>>, frame: Frame) -> egui_glow::CallbackFn {
        egui_glow::CallbackFn::new(move |_info, painter| {
            if let Ok(mut r) = renderer.lock() {
                r.paint(painter.gl(), &frame);
            }
        })
    }

    /// Why the view cannot draw, once the GPU refused something.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Draws `frame` into the current viewport, uploading what changed first.
    pub fn paint(&mut self, gl: &glow::Context, frame: &Frame) {
        if self.error.is_some() {
            return;
        }
        if self.programs.is_none() {
            match unsafe { Programs::new(gl) } {
                Ok(p) => self.programs = Some(p),
                Err(e) => {
                    self.error = Some(format!("the 3D view's shaders failed: {e}"));
                    return;
                }
            }
        }
        if let Err(e) = self.draw_all(gl, frame) {
            self.error = Some(format!("the 3D view could not upload its geometry: {e}"));
        }
        unsafe {
            gl.bind_vertex_array(None);
            gl.use_program(None);
            gl.disable(glow::DEPTH_TEST);
            if self.programs.as_ref().is_some_and(|p| !p.embedded) {
                gl.disable(glow::PROGRAM_POINT_SIZE);
            }
        }
    }

    fn draw_all(&mut self, gl: &glow::Context, frame: &Frame) -> Result<(), String> {
        let Some(programs) = &self.programs else {
            return Ok(());
        };
        let embedded = programs.embedded;
        unsafe {
            gl.enable(glow::DEPTH_TEST);
            gl.depth_func(glow::LEQUAL);
            gl.depth_mask(true);
            gl.clear_depth_f32(1.0);
            let [r, g, b, a] = BACKGROUND;
            gl.clear_color(r, g, b, a);
            gl.clear(glow::COLOR_BUFFER_BIT | glow::DEPTH_BUFFER_BIT);
            gl.disable(glow::BLEND);
            if !embedded {
                gl.enable(glow::PROGRAM_POINT_SIZE);
            }
        }

        // Shaded triangles.
        let mesh = &programs.mesh;
        unsafe { gl.use_program(Some(mesh.program)) };
        mesh.set_mat4(gl, "u_mvp", &frame.view_projection);
        mesh.set_mat4(gl, "u_view", &frame.view);
        mesh.set_mat4(gl, "u_model", &Mat4::IDENTITY);
        let shade = |slot: &mut Slot, revision: u64, m: &ShadedMesh, color: [f32; 4]| {
            let b = slot.sync(gl, revision, &m.positions, Some(&m.indices), Layout::Mesh)?;
            mesh.set_vec4(gl, "u_color", color);
            if !m.indices.is_empty() {
                unsafe {
                    gl.bind_vertex_array(Some(b.vao));
                    gl.draw_elements(
                        glow::TRIANGLES,
                        m.indices.len() as i32,
                        glow::UNSIGNED_INT,
                        0,
                    );
                }
            }
            Ok::<(), String>(())
        };
        if let Some((rev, m)) = &frame.model {
            shade(&mut self.model, *rev, m, MODEL_COLOR)?;
        }
        if let Some((rev, stock)) = &frame.stock {
            if let StockGeometry::Shaded(m) = &**stock {
                shade(&mut self.stock, *rev, m, STOCK_COLOR)?;
            }
        }
        if let Some(m) = &frame.tool {
            mesh.set_mat4(gl, "u_model", m);
            shade(&mut self.tool, 1, tool_glyph(), TOOL_COLOR)?;
        }

        // Lines and points.
        let (solid, cut) = (&programs.solid, &programs.cut);
        for p in [solid, cut] {
            unsafe { gl.use_program(Some(p.program)) };
            p.set_mat4(gl, "u_mvp", &frame.view_projection);
            p.set_f32(gl, "u_bias", LINE_DEPTH_BIAS);
            p.set_f32(gl, "u_playback", frame.playback);
            p.set_f32(gl, "u_hide_after", f32::from(frame.hide_after_playback));
            p.set_f32(gl, "u_point_size", 1.0);
            p.set_f32(gl, "u_dash", 0.0);
            p.set_f32(gl, "u_round", 0.0);
        }
        // `cut` is in use.
        if let Some((rev, path)) = &frame.path {
            let b = self
                .path
                .sync(gl, *rev, &path.vertices, None, Layout::Line)?;
            let dash = DASH_POINTS / frame.points_per_mm.max(1e-6);
            cut.set_f32(gl, "u_dash", dash);
            for r in &frame.path_ranges[MoveKind::Rapid.index()] {
                draw(gl, b, glow::LINES, r.clone());
            }
            cut.set_f32(gl, "u_dash", 0.0);
            if !frame.hide_after_playback {
                unsafe { gl.use_program(Some(solid.program)) };
            }
            for kind in [MoveKind::Feed, MoveKind::Plunge] {
                for r in &frame.path_ranges[kind.index()] {
                    draw(gl, b, glow::LINES, r.clone());
                }
            }
        }
        if let Some((rev, v)) = &frame.markers {
            let b = self.markers.sync(gl, *rev, v, None, Layout::Line)?;
            unsafe { gl.use_program(Some(cut.program)) };
            cut.set_f32(gl, "u_playback", f32::MAX);
            cut.set_f32(gl, "u_point_size", MARKER_SIZE);
            cut.set_f32(gl, "u_round", 1.0);
            cut.set_f32(gl, "u_bias", 4.0 * LINE_DEPTH_BIAS);
            draw(gl, b, glow::POINTS, 0..v.len() as u32);
        }
        // Stock edges and the selected move are never dimmed.
        unsafe { gl.use_program(Some(solid.program)) };
        solid.set_f32(gl, "u_playback", f32::MAX);
        if let Some((rev, stock)) = &frame.stock {
            if let StockGeometry::Edges(v) = &**stock {
                let b = self.stock.sync(gl, *rev, v, None, Layout::Line)?;
                draw(gl, b, glow::LINES, 0..v.len() as u32);
            }
        }
        if let Some((rev, v)) = &frame.highlight {
            let b = self.highlight.sync(gl, *rev, v, None, Layout::Line)?;
            unsafe { gl.disable(glow::DEPTH_TEST) };
            draw(gl, b, glow::LINES, 0..v.len() as u32);
        }
        Ok(())
    }
}

/// The cutter glyph's triangles, made once.
fn tool_glyph() -> &'static ShadedMesh {
    static GLYPH: std::sync::OnceLock<ShadedMesh> = std::sync::OnceLock::new();
    GLYPH.get_or_init(|| super::scene::unit_cylinder(24))
}
