// hct-ffi: OMPL 1.5 behind hct-plan's planner interface.
//
// A real-vector state space with the problem's bounds; validity and motion checks call
// back into Rust (`state_valid`, `motion_valid`); the termination condition polls Rust
// (`should_stop`) besides OMPL's own timer; planners by name with named parameters; OMPL's
// RNG seeded before the planner is built; OMPL's log routed into Rust.

#include "hct-ffi/cpp/ompl_shim.h"
#include "hct-ffi/src/ompl.rs.h"

#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>

#include <ompl/base/MotionValidator.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <ompl/geometric/planners/est/BiEST.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/fmt/BFMT.h>
#include <ompl/geometric/planners/fmt/FMT.h>
#include <ompl/geometric/planners/informedtrees/ABITstar.h>
#include <ompl/geometric/planners/informedtrees/AITstar.h>
#include <ompl/geometric/planners/informedtrees/BITstar.h>
#include <ompl/geometric/planners/prm/LazyPRM.h>
#include <ompl/geometric/planners/prm/LazyPRMstar.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/prm/PRMstar.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/InformedRRTstar.h>
#include <ompl/geometric/planners/rrt/LazyRRT.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTsharp.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/geometric/planners/stride/STRIDE.h>

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace hct_ompl {
namespace {

using Alloc = std::function<ob::PlannerPtr(const ob::SpaceInformationPtr &)>;

template <typename P>
Alloc alloc() {
    return [](const ob::SpaceInformationPtr &si) { return std::make_shared<P>(si); };
}

const std::map<std::string, Alloc> &registry() {
    static const std::map<std::string, Alloc> r = {
        {"RRTConnect", alloc<og::RRTConnect>()}, {"RRT", alloc<og::RRT>()},
        {"RRTstar", alloc<og::RRTstar>()},       {"InformedRRTstar", alloc<og::InformedRRTstar>()},
        {"RRTsharp", alloc<og::RRTsharp>()},     {"LazyRRT", alloc<og::LazyRRT>()},
        {"TRRT", alloc<og::TRRT>()},             {"BiTRRT", alloc<og::BiTRRT>()},
        {"PRM", alloc<og::PRM>()},               {"PRMstar", alloc<og::PRMstar>()},
        {"LazyPRM", alloc<og::LazyPRM>()},       {"LazyPRMstar", alloc<og::LazyPRMstar>()},
        {"BITstar", alloc<og::BITstar>()},       {"ABITstar", alloc<og::ABITstar>()},
        {"AITstar", alloc<og::AITstar>()},       {"FMT", alloc<og::FMT>()},
        {"BFMT", alloc<og::BFMT>()},             {"EST", alloc<og::EST>()},
        {"BiEST", alloc<og::BiEST>()},           {"STRIDE", alloc<og::STRIDE>()},
        // Not offered: KPIECE1, BKPIECE1, LBKPIECE1 and SBL abort inside Debian's OMPL 1.5.2
        // built against Eigen 3.4 (an Eigen::Ref resize assertion in the projection code).
    };
    return r;
}

const double *values(const ob::State *s) {
    return s->as<ob::RealVectorStateSpace::StateType>()->values;
}

class RustValidity : public ob::StateValidityChecker {
public:
    RustValidity(const ob::SpaceInformationPtr &si, Callbacks &cb, std::size_t dim)
        : ob::StateValidityChecker(si), cb_(cb), dim_(dim) {}
    bool isValid(const ob::State *s) const override {
        return state_valid(cb_, rust::Slice<const double>(values(s), dim_));
    }

private:
    Callbacks &cb_;
    std::size_t dim_;
};

class RustMotion : public ob::MotionValidator {
public:
    RustMotion(const ob::SpaceInformationPtr &si, Callbacks &cb, std::size_t dim)
        : ob::MotionValidator(si), cb_(cb), dim_(dim) {}

    bool checkMotion(const ob::State *a, const ob::State *b) const override {
        bool ok = motion_valid(cb_, rust::Slice<const double>(values(a), dim_),
                               rust::Slice<const double>(values(b), dim_));
        if (ok) ++valid_; else ++invalid_;
        return ok;
    }

    // The last valid state along a–b, found by stepping at the space's resolution with the
    // Rust state checker (used by lazy and tree planners that extend up to an obstacle).
    bool checkMotion(const ob::State *a, const ob::State *b,
                     std::pair<ob::State *, double> &lastValid) const override {
        if (checkMotion(a, b)) return true;
        const auto *space = si_->getStateSpace().get();
        unsigned int n = space->validSegmentCount(a, b);
        ob::State *q = si_->allocState();
        double last = 0.0;
        for (unsigned int i = 1; i <= n; ++i) {
            double t = static_cast<double>(i) / n;
            space->interpolate(a, b, t, q);
            if (!state_valid(cb_, rust::Slice<const double>(values(q), dim_))) break;
            last = t;
        }
        if (lastValid.first != nullptr) space->interpolate(a, b, last, lastValid.first);
        lastValid.second = last;
        si_->freeState(q);
        return false;
    }

private:
    Callbacks &cb_;
    std::size_t dim_;
};

class RustLog : public ompl::msg::OutputHandler {
public:
    void log(const std::string &text, ompl::msg::LogLevel level, const char *, int) override {
        log_message(static_cast<int>(level), text);
    }
};

}  // namespace

rust::Vec<rust::String> planner_names() {
    rust::Vec<rust::String> v;
    for (const auto &kv : registry()) v.push_back(rust::String(kv.first));
    return v;
}

rust::Vec<rust::String> planner_params(rust::Str planner) {
    auto it = registry().find(std::string(planner));
    if (it == registry().end()) throw std::invalid_argument("unknown OMPL planner");
    auto space = std::make_shared<ob::RealVectorStateSpace>(1);
    space->setBounds(0.0, 1.0);
    auto si = std::make_shared<ob::SpaceInformation>(space);
    auto p = it->second(si);
    std::vector<std::string> names;
    p->params().getParamNames(names);
    rust::Vec<rust::String> v;
    // "name\tsuggestion": OMPL's range suggestion ("min:step:max", or "a,b,..." for a
    // choice), empty where the parameter has none.
    for (const auto &n : names) {
        std::string suggestion = p->params().hasParam(n) ? p->params()[n].getRangeSuggestion() : "";
        v.push_back(rust::String(n + "\t" + suggestion));
    }
    return v;
}

void install_log_handler() {
    static RustLog handler;
    static bool installed = false;
    if (!installed) {
        ompl::msg::useOutputHandler(&handler);
        ompl::msg::setLogLevel(ompl::msg::LOG_DEBUG);
        installed = true;
    }
}

PlanReply plan(const PlanRequest &req, Callbacks &cb) {
    const std::size_t dim = req.lower.size();
    if (dim == 0 || req.upper.size() != dim || req.start.size() != dim ||
        req.goals.size() % dim != 0 || req.goals.empty())
        throw std::invalid_argument("malformed request: dimensions disagree");
    auto it = registry().find(std::string(req.planner));
    if (it == registry().end())
        throw std::invalid_argument("unknown OMPL planner `" + std::string(req.planner) + "`");

    // Seed the generator of every RNG this run will create, before any exists.
    ompl::RNG::setSeed(req.seed == 0 ? 1 : req.seed);

    auto space = std::make_shared<ob::RealVectorStateSpace>(dim);
    ob::RealVectorBounds bounds(dim);
    for (std::size_t i = 0; i < dim; ++i) {
        bounds.setLow(i, req.lower[i]);
        bounds.setHigh(i, req.upper[i]);
    }
    space->setBounds(bounds);
    if (req.resolution > 0.0) space->setLongestValidSegmentFraction(req.resolution);
    auto si = std::make_shared<ob::SpaceInformation>(space);
    si->setStateValidityChecker(std::make_shared<RustValidity>(si, cb, dim));
    si->setMotionValidator(std::make_shared<RustMotion>(si, cb, dim));
    si->setup();

    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    ob::ScopedState<> start(space);
    for (std::size_t i = 0; i < dim; ++i) start[i] = req.start[i];
    pdef->addStartState(start);
    auto goal = std::make_shared<ob::GoalStates>(si);
    for (std::size_t g = 0; g < req.goals.size() / dim; ++g) {
        ob::ScopedState<> q(space);
        for (std::size_t i = 0; i < dim; ++i) q[i] = req.goals[g * dim + i];
        goal->addState(q);
    }
    goal->setThreshold(req.goal_tolerance);
    pdef->setGoal(goal);
    auto objective = std::make_shared<ob::PathLengthOptimizationObjective>(si);
    if (req.first_solution)
        objective->setCostThreshold(ob::Cost(std::numeric_limits<double>::infinity()));
    pdef->setOptimizationObjective(objective);

    ob::PlannerPtr planner = it->second(si);
    for (std::size_t i = 0; i < req.param_names.size(); ++i) {
        std::string name(req.param_names[i]), value(req.param_values[i]);
        if (!planner->params().hasParam(name))
            throw std::invalid_argument("planner `" + planner->getName() +
                                        "` has no parameter `" + name + "`");
        if (!planner->params().setParam(name, value))
            throw std::invalid_argument("parameter `" + name + "` rejects value `" + value + "`");
    }
    planner->setProblemDefinition(pdef);
    planner->setup();

    // "Solved" for the Rust termination: an exact solution in the problem definition, or an
    // optimising planner's intermediate solution (they add theirs to pdef only at the end).
    bool found = false;
    pdef->setIntermediateSolutionCallback(
        [&found](const ob::Planner *, const std::vector<const ob::State *> &, const ob::Cost) {
            found = true;
        });
    auto stop = ob::plannerOrTerminationCondition(
        ob::timedPlannerTerminationCondition(req.time_limit),
        ob::PlannerTerminationCondition(
            [&cb, &pdef, &found] { return should_stop(cb, found || pdef->hasExactSolution()); }));
    ob::PlannerStatus status = planner->solve(stop);

    PlanReply reply;
    reply.status = static_cast<int>(status.operator ob::PlannerStatus::StatusType());
    reply.approximate = pdef->hasApproximateSolution();
    reply.raw_length = 0.0;
    reply.length = 0.0;
    reply.states = 0;
    if (pdef->hasSolution()) {
        auto path = std::dynamic_pointer_cast<og::PathGeometric>(pdef->getSolutionPath());
        if (path) {
            reply.raw_length = path->length();
            if (req.simplify && !reply.approximate) {
                og::PathSimplifier simplifier(si);
                simplifier.simplify(*path, std::max(0.0, req.simplify_time));
            }
            reply.length = path->length();
            for (std::size_t k = 0; k < path->getStateCount(); ++k) {
                const double *v = values(path->getState(k));
                for (std::size_t i = 0; i < dim; ++i) reply.path.push_back(v[i]);
            }
        }
    }
    ob::PlannerData data(si);
    planner->getPlannerData(data);
    reply.states = data.numVertices();
    return reply;
}

}  // namespace hct_ompl
