// The bindings every convolution kernel family shares (conv, conv_tiled, dwconv, conv_gemm), so
// the Rust side binds them the same way: the uniform `Params` (each family declares its own
// struct of that name), the weights (each family's own layout, vec4 of 4 values), the bias
// (blocks of 4 output channels, always f32: it is small), and the input, residual and output
// activations. The activations are all read_write: wgpu rejects one buffer bound both
// read-only and writable in one dispatch, and C2f reads and writes slices of one buffer.
//
// Weights and activations are in the storage precision `Store`, which the including file
// declares: `alias Store = f32;` in the families of the gpu table (conv_gemm, conv, dwconv's
// `dwconv`), whose f16 variant makes it f16 (src/gpu/device_table.rs); they load through
// f32(..) / vec4<f32>(..), store through Store(..) and accumulate in f32. The lavapipe-only
// conv_tiled declares it with a comment on the same line, which marks a file without an f16
// variant.

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> wts: array<vec4<Store>>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> x: array<Store>;
@group(0) @binding(4) var<storage, read_write> res: array<Store>;
@group(0) @binding(5) var<storage, read_write> y: array<Store>;
