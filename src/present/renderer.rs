//! The GPU side of the presenter: every stimulus uploaded once as an 8-bit
//! texture, the texts rasterised and uploaded, and one pipeline
//! (`quad.wgsl`) that draws a [`Screen`] into any colour target.
//!
//! The same [`Renderer`] draws into the window's surface and into an
//! offscreen texture ([`Renderer::render_to_image`]), which is how the tests
//! check what a subject sees.

use std::collections::HashMap;

use wgpu::util::DeviceExt;

use super::gpu::Gpu;
use super::images::StimulusImage;
use super::screens::{self, Look, TextScreen};
use super::text::{TextBlock, Typesetter};
use super::PresentError;
use crate::experiment::texts::ScreenTexts;
use crate::experiment::trial::{Rect, Screen};

/// What `quad.wgsl` does with a rectangle (its `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    ImageNative = 0,
    ImageScaled = 1,
    Text = 2,
    Disc = 3,
}

/// One rectangle with its texture and uniforms.
#[derive(Debug)]
struct Drawable {
    texture: wgpu::Texture,
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// Draws screens. See the module documentation.
#[derive(Debug)]
pub struct Renderer {
    gpu: Gpu,
    format: wgpu::TextureFormat,
    pipeline: wgpu::RenderPipeline,
    bind_group_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    look: Look,
    typesetter: Typesetter,
    words: ScreenTexts,
    /// Texts typeset for the screen now up (consent, feedback, break,
    /// preview), by text; cleared on resize.
    dynamic: HashMap<String, (Drawable, Rect)>,
    width_px: u32,
    height_px: u32,
    stimulus_rect: Rect,
    stimuli: HashMap<String, Drawable>,
    texts: HashMap<TextScreen, (Drawable, TextBlock, Rect)>,
    dot: Drawable,
    dot_centre: (f64, f64),
}

const UNIFORM_BYTES: u64 = 48;

impl Renderer {
    /// A renderer drawing `width_px × height_px` targets of `format`, with
    /// every stimulus in `images` uploaded, the stimulus drawn in
    /// `stimulus_rect` and the calibration dot at `dot_centre`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        gpu: &Gpu,
        format: wgpu::TextureFormat,
        look: Look,
        texts: ScreenTexts,
        images: &[StimulusImage],
        width_px: u32,
        height_px: u32,
        stimulus_rect: Rect,
        dot_centre: (f64, f64),
    ) -> Renderer {
        let device = &gpu.device;
        let shader = device.create_shader_module(wgpu::include_wgsl!("quad.wgsl"));
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("quad"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: wgpu::BufferSize::new(UNIFORM_BYTES),
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("quad"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("quad"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                ..Default::default()
            },
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("stimulus scaled"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let empty = TextBlock {
            width_px: 1,
            height_px: 1,
            coverage: vec![0],
        };
        let mut renderer = Renderer {
            gpu: gpu.clone(),
            format,
            dot: Drawable::new(gpu, &bind_group_layout, &sampler, "dot", 1, 1, &[0]),
            pipeline,
            sampler,
            look,
            typesetter: Typesetter::new(),
            words: texts,
            dynamic: HashMap::new(),
            width_px,
            height_px,
            stimulus_rect,
            stimuli: HashMap::new(),
            texts: HashMap::new(),
            dot_centre,
            bind_group_layout,
        };
        for image in images {
            let d = Drawable::new(
                gpu,
                &renderer.bind_group_layout,
                &renderer.sampler,
                &image.file,
                image.width_px,
                image.height_px,
                &image.pixels,
            );
            renderer.stimuli.insert(image.file.clone(), d);
        }
        for kind in [TextScreen::Instructions, TextScreen::Pause, TextScreen::End] {
            let d = Drawable::new(
                gpu,
                &renderer.bind_group_layout,
                &renderer.sampler,
                "text",
                1,
                1,
                &[0],
            );
            renderer
                .texts
                .insert(kind, (d, empty.clone(), stimulus_rect));
        }
        renderer.layout(width_px, height_px, stimulus_rect, dot_centre);
        renderer
    }

    /// Lays every screen out again for a `width_px × height_px` target.
    pub fn layout(
        &mut self,
        width_px: u32,
        height_px: u32,
        stimulus_rect: Rect,
        dot_centre: (f64, f64),
    ) {
        (self.width_px, self.height_px) = (width_px, height_px);
        self.stimulus_rect = stimulus_rect;
        self.dot_centre = dot_centre;
        self.dynamic.clear();
        let size_px = screens::text_size_px(height_px);
        let max_width_px = screens::text_max_width_px(width_px, size_px);
        for kind in [TextScreen::Instructions, TextScreen::Pause, TextScreen::End] {
            let text = match kind {
                TextScreen::Instructions => self.words.instructions.clone(),
                TextScreen::Pause => self.words.pause.clone(),
                TextScreen::End => self.words.end(None),
            };
            let block = self.typesetter.set(&text, size_px, max_width_px);
            let rect = screens::text_rect(width_px, height_px, block.width_px, block.height_px);
            let d = self.text_drawable(&block);
            self.texts.insert(kind, (d, block, rect));
        }
        let scaled = stimulus_rect.width_px.round() as u32
            != self
                .stimuli
                .iter()
                .find(|(k, _)| !k.starts_with("preview:"))
                .map_or(0, |(_, d)| d.texture.width());
        let stimulus_mode = if scaled {
            Mode::ImageScaled
        } else {
            Mode::ImageNative
        };
        for (key, d) in &self.stimuli {
            if key.starts_with("preview:") {
                let (rect, mode) = self.preview_placement(d);
                self.write_uniform(d, rect, mode);
            } else {
                self.write_uniform(d, stimulus_rect, stimulus_mode);
            }
        }
        for (d, _, rect) in self.texts.values() {
            self.write_uniform(d, *rect, Mode::Text);
        }
        let (cx, cy) = dot_centre;
        let dot = screens::dot_rect(cx, cy, self.look.dot_radius_px);
        self.write_uniform(&self.dot, dot, Mode::Disc);
    }

    fn write_uniform(&self, d: &Drawable, rect: Rect, mode: Mode) {
        let grey = |g: u8| f32::from(g) / 255.0;
        let values: [f32; 12] = [
            rect.x_px as f32,
            rect.y_px as f32,
            rect.width_px as f32,
            rect.height_px as f32,
            self.width_px as f32,
            self.height_px as f32,
            0.0,
            0.0,
            grey(self.look.ink_grey),
            grey(self.look.background_grey),
            self.look.dot_radius_px as f32,
            f32::from(mode as u8),
        ];
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.gpu.queue.write_buffer(&d.uniform, 0, &bytes);
    }

    /// Uploads more images (target previews) after creation.
    pub fn add_images(&mut self, images: &[StimulusImage]) {
        for image in images {
            let d = Drawable::new(
                &self.gpu,
                &self.bind_group_layout,
                &self.sampler,
                &image.file,
                image.width_px,
                image.height_px,
                &image.pixels,
            );
            let (rect, mode) = self.preview_placement(&d);
            self.write_uniform(&d, rect, mode);
            self.stimuli.insert(image.file.clone(), d);
        }
    }

    /// Where a preview image goes and how it is sampled
    /// ([`screens::preview_rect`]).
    fn preview_rect(&self, d: &Drawable) -> Rect {
        self.preview_placement(d).0
    }

    fn preview_placement(&self, d: &Drawable) -> (Rect, Mode) {
        let (rect, scaled) = screens::preview_rect(
            self.width_px,
            self.height_px,
            d.texture.width(),
            d.texture.height(),
        );
        let mode = if scaled {
            Mode::ImageScaled
        } else {
            Mode::ImageNative
        };
        (rect, mode)
    }

    /// Typesets `text` (if not done yet) at `placement`: `None` centred,
    /// `Some(y)` with its top at `y`, centred horizontally.
    fn text_at(&mut self, text: &str, top_px: Option<f64>, markdown: bool) {
        let key = format!("{top_px:?}|{markdown}|{text}");
        if self.dynamic.contains_key(&key) {
            return;
        }
        let size_px = screens::text_size_px(self.height_px);
        let max_width_px = screens::text_max_width_px(self.width_px, size_px);
        let block = if markdown {
            self.typesetter.set_markdown(text, size_px, max_width_px)
        } else {
            self.typesetter.set(text, size_px, max_width_px)
        };
        let mut rect = screens::text_rect(
            self.width_px,
            self.height_px,
            block.width_px,
            block.height_px,
        );
        if let Some(y) = top_px {
            rect.y_px = y.floor();
        }
        let d = self.text_drawable(&block);
        self.write_uniform(&d, rect, Mode::Text);
        self.dynamic.insert(key, (d, rect));
    }

    fn text_drawable(&self, block: &TextBlock) -> Drawable {
        Drawable::new(
            &self.gpu,
            &self.bind_group_layout,
            &self.sampler,
            "text",
            block.width_px.max(1),
            block.height_px.max(1),
            if block.coverage.is_empty() {
                &[0]
            } else {
                &block.coverage
            },
        )
    }

    /// The consent text (Markdown) from part `first` on that fits above
    /// the key line, as one string.
    fn consent_text(&self, first: usize) -> String {
        let size_px = screens::text_size_px(self.height_px);
        let max_width_px = screens::text_max_width_px(self.width_px, size_px);
        let room = f64::from(self.height_px) * 0.78;
        let mut text = String::new();
        for p in self.words.consent.iter().skip(first) {
            let candidate = if text.is_empty() {
                p.clone()
            } else {
                format!("{text}\n\n{p}")
            };
            let height = f64::from(
                self.typesetter
                    .set_markdown(&candidate, size_px, max_width_px)
                    .height_px,
            );
            if height > room && !text.is_empty() {
                break;
            }
            text = candidate;
        }
        text
    }

    /// Makes ready what `screen` needs that is not prepared at creation
    /// (its texts). Call before drawing a newly shown screen.
    pub fn prepare(&mut self, screen: &Screen) {
        for (text, top, markdown) in self.screen_texts(screen) {
            self.text_at(&text, top, markdown);
        }
    }

    /// The texts drawn on `screen` that are typeset when it is shown
    /// (consent, feedback, break, participant fields, preview), as given
    /// to the typesetter: what the window draws in words (for tests).
    #[must_use]
    pub fn drawn_texts(&self, screen: &Screen) -> Vec<String> {
        let fixed = match screen {
            Screen::Instructions => Some(self.words.instructions.clone()),
            Screen::Pause => Some(self.words.pause.clone()),
            Screen::End => Some(self.words.end(None)),
            _ => None,
        };
        fixed
            .into_iter()
            .chain(self.screen_texts(screen).into_iter().map(|(t, ..)| t))
            .collect()
    }

    /// The dynamic texts of a screen, where they go and whether they are
    /// Markdown.
    fn screen_texts(&self, screen: &Screen) -> Vec<(String, Option<f64>, bool)> {
        let h = f64::from(self.height_px);
        match screen {
            Screen::Consent { paragraph } => vec![
                (self.consent_text(*paragraph), Some(h * 0.05), true),
                (self.words.consent_keys.clone(), Some(h * 0.88), false),
            ],
            Screen::Feedback { text, .. } => vec![(text.clone(), None, false)],
            Screen::Break { .. } => vec![(self.words.break_text.clone(), None, false)],
            Screen::ParticipantFields => {
                vec![(self.words.participant_fields.clone(), None, false)]
            }
            Screen::Preview { layout, image, .. } => {
                let below = self
                    .stimuli
                    .get(&super::images::preview_key_for(
                        layout.as_deref(),
                        image.as_deref(),
                    ))
                    .map_or(h * 0.5, |d| {
                        let r = self.preview_rect(d);
                        r.y_px + r.height_px + screens::text_size_px(self.height_px) as f64
                    });
                vec![(self.words.preview.clone(), Some(below), false)]
            }
            _ => Vec::new(),
        }
    }

    /// The format this renderer draws in.
    #[must_use]
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// The text block of a text screen and where it is drawn (for tests).
    #[must_use]
    pub fn text_block(&self, kind: TextScreen) -> (&TextBlock, Rect) {
        let (_, block, rect) = &self.texts[&kind];
        (block, *rect)
    }

    /// Records the drawing of `screen` into `view` (of this renderer's
    /// format and size) on `encoder`.
    pub fn draw(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        screen: &Screen,
    ) -> Result<(), PresentError> {
        let missing = |what: &str| PresentError::Gpu(format!("{what} was not prepared"));
        let mut drawables: Vec<&Drawable> = match screen {
            Screen::Instructions => vec![&self.texts[&TextScreen::Instructions].0],
            Screen::Pause => vec![&self.texts[&TextScreen::Pause].0],
            Screen::End => vec![&self.texts[&TextScreen::End].0],
            Screen::Calibration { .. } => vec![&self.dot],
            Screen::Stimulus { image, .. } => vec![self
                .stimuli
                .get(image)
                .ok_or_else(|| PresentError::Gpu(format!("stimulus {image} was not uploaded")))?],
            Screen::Preview { layout, image, .. } => vec![self
                .stimuli
                .get(&super::images::preview_key_for(
                    layout.as_deref(),
                    image.as_deref(),
                ))
                .ok_or_else(|| {
                    missing(&match image {
                        Some(image) => format!("the preview image {image}"),
                        None => {
                            format!("the target preview of {}", layout.as_deref().unwrap_or("?"))
                        }
                    })
                })?],
            Screen::Consent { .. }
            | Screen::ParticipantFields
            | Screen::Feedback { .. }
            | Screen::Break { .. } => Vec::new(),
        };
        for (text, top, markdown) in self.screen_texts(screen) {
            let key = format!("{top:?}|{markdown}|{text}");
            drawables.push(&self.dynamic.get(&key).ok_or_else(|| missing("a text"))?.0);
        }
        let bg = f64::from(self.look.background_grey) / 255.0;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("screen"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg,
                        g: bg,
                        b: bg,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        pass.set_pipeline(&self.pipeline);
        for drawable in drawables {
            pass.set_bind_group(0, &drawable.bind_group, &[]);
            pass.draw(0..4, 0..1);
        }
        Ok(())
    }

    /// Draws `screen` into a new offscreen texture and reads it back
    /// (call [`Renderer::prepare`] first for screens with dynamic text).
    pub fn render_to_image(&self, screen: &Screen) -> Result<image::RgbaImage, PresentError> {
        let (w, h) = (self.width_px, self.height_px);
        let device = &self.gpu.device;
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: self.format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let padded = (4 * w).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: u64::from(padded * h),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        self.draw(
            &mut encoder,
            &target.create_view(&Default::default()),
            screen,
        )?;
        encoder.copy_texture_to_buffer(
            target.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(h),
                },
            },
            target.size(),
        );
        self.gpu.queue.submit([encoder.finish()]);
        let slice = buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| PresentError::Gpu(e.to_string()))?;
        let mapped = slice
            .get_mapped_range()
            .map_err(|e| PresentError::Gpu(e.to_string()))?;
        let bgra = matches!(
            self.format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let mut pixels = Vec::with_capacity((4 * w * h) as usize);
        for row in mapped.chunks(padded as usize).take(h as usize) {
            for px in row[..(4 * w) as usize].chunks(4) {
                if bgra {
                    pixels.extend_from_slice(&[px[2], px[1], px[0], px[3]]);
                } else {
                    pixels.extend_from_slice(px);
                }
            }
        }
        drop(mapped);
        buffer.unmap();
        Ok(image::RgbaImage::from_raw(w, h, pixels).expect("w × h × 4 bytes"))
    }
}

impl Drawable {
    #[allow(clippy::too_many_arguments)]
    fn new(
        gpu: &Gpu,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        label: &str,
        width_px: u32,
        height_px: u32,
        pixels: &[u8],
    ) -> Drawable {
        let texture = gpu.device.create_texture_with_data(
            &gpu.queue,
            &wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: width_px,
                    height: height_px,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            pixels,
        );
        let uniform = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: UNIFORM_BYTES,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view = texture.create_view(&Default::default());
        let bind_group = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(sampler),
                },
            ],
        });
        Drawable {
            texture,
            uniform,
            bind_group,
        }
    }
}
