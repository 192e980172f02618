//! What one view of the canvas draws besides the grid and the axes: parts of the path
//! strips uploaded once, and the segment pairs made anew each frame (cursors, ports,
//! shafts, tip markers). The live view, the replay and the expert comparison fill it; the
//! renderer draws it. Kept apart from the renderer so that what goes in can be tested
//! without a GPU.

use std::ops::Range;

use crate::geometry::LineVertex;

/// What one view draws this frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pane {
    /// Parts of the uploaded path strips (vertex ranges).
    pub ranges: Vec<Range<u32>>,
    /// Segment pairs: cursors, ports, shafts.
    pub markers: Vec<LineVertex>,
}
