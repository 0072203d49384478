// One screen-aligned rectangle per draw, in target pixels. What fills it
// depends on `mode`:
//   0  a stimulus at native size: texel (x, y) to pixel (rect.x + x, rect.y + y),
//      fetched exactly (no filtering), so grey values pass through unchanged;
//   1  a stimulus scaled to the rectangle (display.scaling = "fit"), filtered;
//   2  text: the texture is glyph coverage, mixed from background to ink;
//   3  a disc filling the rectangle's inscribed circle of radius `radius`,
//      its edge antialiased over one pixel.
// Greys are written to a non-sRGB target: what is computed is what is shown.

struct Quad {
    // Left, top, width, height in target pixels.
    rect: vec4<f32>,
    // Target width and height in pixels; zw unused.
    target_size: vec4<f32>,
    // Ink grey, background grey (0-1), disc radius in pixels, mode.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> quad: Quad;
@group(0) @binding(1) var image: texture_2d<f32>;
@group(0) @binding(2) var image_sampler: sampler;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// Four vertices as a triangle strip: (0,0), (1,0), (0,1), (1,1).
@vertex
fn vs_main(@builtin(vertex_index) index: u32) -> VertexOut {
    let corner = vec2<f32>(f32(index & 1u), f32((index >> 1u) & 1u));
    let pixel = quad.rect.xy + corner * quad.rect.zw;
    let ndc = vec2<f32>(
        pixel.x / quad.target_size.x * 2.0 - 1.0,
        1.0 - pixel.y / quad.target_size.y * 2.0,
    );
    var out: VertexOut;
    out.position = vec4<f32>(ndc, 0.0, 1.0);
    out.uv = corner;
    return out;
}

fn grey(v: f32) -> vec4<f32> {
    return vec4<f32>(v, v, v, 1.0);
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let mode = u32(quad.params.w);
    let ink = quad.params.x;
    let background = quad.params.y;
    // Fragment positions are pixel centres (x + 0.5); the rectangle's
    // corner is on whole pixels, so this is the texel under the pixel.
    let texel = vec2<i32>(floor(in.position.xy - quad.rect.xy));
    if mode == 0u {
        return grey(textureLoad(image, texel, 0).r);
    }
    if mode == 1u {
        return grey(textureSampleLevel(image, image_sampler, in.uv, 0.0).r);
    }
    if mode == 2u {
        let coverage = textureLoad(image, texel, 0).r;
        return grey(mix(background, ink, coverage));
    }
    let centre = quad.rect.xy + quad.rect.zw * 0.5;
    let radius = quad.params.z;
    let coverage = clamp(radius + 0.5 - distance(in.position.xy, centre), 0.0, 1.0);
    return grey(mix(background, ink, coverage));
}
