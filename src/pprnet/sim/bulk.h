// pprnet/sim/bulk.h — bulk piles: tens of parts heaped several layers deep
// in a tote sized to the parts, framed by a camera that sees the whole tote
// interior (docs/sim.md, "Bulk piles"). Siléane's scenes look like this; the
// default scatter piles (PileOptions' defaults: up to 30 parts in a
// 600 × 400 mm tote) leave nearly every part visible.
//
// Usage:
//   std::vector<sim::Part> parts{sim::make_part("hex_nut")};
//   sim::BulkSizingOptions b;           // 3 layers, aspect 4:3
//   sim::PileOptions pile = sim::bulk_pile_options(parts, {}, 80, b);
//   Camera cam = sim::frame_tote(pile.tote, default_camera());
//
// Sizing rule. For each class, e0 ≥ e1 ≥ e2 are the extents of its mesh's
// axis-aligned box in the part frame (the canonical, principal frame for
// library parts) and d = 2 × its bounding radius about the origin. With the
// classes' drop weights w (mean ⟨·⟩ over the weights):
//   floor area   A = N ⟨e0 e1⟩ / layers      (N flat footprints cover the floor `layers` times)
//   length × width = √(A·aspect) × √(A/aspect), each at least 1.5 max d
//   wall height  H = max(max d, layers ⟨e2⟩ + ⟨e1⟩ / 2)
// so that the heap is `layers` parts deep and its top stays below the rim.
// Drops: anywhere over the tote (drop_area 1), from just above the pile
// (rim + [0, ⟨d⟩/2]), one by one, distant instances frozen (freeze_distant).
#pragma once

#include "pprnet/io/camera_io.h"
#include "pprnet/sim/parts.h"
#include "pprnet/sim/pile.h"

#include <vector>

namespace pprnet::sim {

struct BulkSizingOptions {
  double layers = 3.0;        ///< how many times the parts' flat footprints cover the floor (> 0)
  double aspect = 4.0 / 3.0;  ///< tote inner length / width (x / y), > 0; match the camera's image
  double wall = 0.01;         ///< wall and floor thickness (metres)
};

/// Size figures of one part (metres), as the sizing rule uses them.
struct PartSize {
  double e0 = 0, e1 = 0,
         e2 = 0;        ///< axis-aligned box extents in the part frame, sorted e0 ≥ e1 ≥ e2
  double diameter = 0;  ///< 2 × bounding radius about the part's origin
};
PartSize part_size(const Part& part);

/// The tote of the sizing rule (header comment) for `instances` parts drawn
/// with `weights` (empty = uniform). Throws pprnet::Error on no parts,
/// instances < 1, layers or aspect ≤ 0, weights of the wrong size or sum 0.
ToteOptions bulk_tote(const std::vector<Part>& parts, const std::vector<double>& weights,
                      int instances, const BulkSizingOptions& opt = {});

/// `base` with the bulk tote (bulk_tote) and the bulk drop settings
/// (drop_area 1, drop heights rim + [0, ⟨d⟩/2], drop_batch 1,
/// freeze_distant on); max_instances = instances. Other fields kept.
PileOptions bulk_pile_options(const std::vector<Part>& parts, const std::vector<double>& weights,
                              int instances, const BulkSizingOptions& opt = {},
                              PileOptions base = {});

/// `intrinsics` (size, focal lengths) re-placed straight above the tote
/// (looking down −z, image columns along world +x, principal point at the
/// image centre) at the height where the tote's inner rim rectangle fills
/// the image up to `margin` (≥ 1: 1.05 leaves 5 %), so the whole interior
/// (floor and walls) is in view. Clip range: from `headroom` metres above
/// the rim to 0.1 m below the floor. Throws pprnet::Error on margin < 1.
Camera frame_tote(const ToteOptions& tote, const Camera& intrinsics, double margin = 1.05,
                  double headroom = 0.15);

/// Aspect (length / width) of the area the camera sees on a plane facing it:
/// (width / fu) / (height / fv).
double image_aspect(const Camera& camera);

}  // namespace pprnet::sim
