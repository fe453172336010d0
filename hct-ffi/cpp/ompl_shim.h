// hct-ffi: a thin C++ shim between hct-plan's planner interface and OMPL 1.5.
#pragma once

#include <memory>
#include "rust/cxx.h"

namespace hct_ompl {

struct PlanRequest;
struct PlanReply;
struct Callbacks;

// Plans one problem. Validity, motion checks and the stop condition call back into Rust
// through `cb`. Throws (→ Rust `Err`) on an unknown planner or parameter.
PlanReply plan(const PlanRequest &req, Callbacks &cb);

// The planner names `plan` accepts.
rust::Vec<rust::String> planner_names();

// The parameter names of a planner (for error messages and documentation).
rust::Vec<rust::String> planner_params(rust::Str planner);

// Routes OMPL's console output into Rust's `log` facade (idempotent).
void install_log_handler();

}  // namespace hct_ompl
