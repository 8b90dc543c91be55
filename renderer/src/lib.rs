#![doc = "Batched headless wgpu rendering of many arm+hand pose hypotheses (see issue 3)."]
