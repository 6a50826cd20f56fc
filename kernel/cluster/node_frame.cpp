#include "kernel/cluster/node_frame.h"

#include <algorithm>
#include <limits>
#include <memory>

#include "kernel/util/error.h"

namespace sortlast {

void exchange_while_rendering(RenderProgress& job, Communicator& comm, SpanExchange& spans,
                              TileImage& shared, const NodeFrameSettings& settings,
                              const std::function<double()>& clock, double& busy) {
  int64_t opaque = 0;
  RowMask rows(shared.rect().y0, shared.rect().y1);  // where the `opaque` pixels are
  // A node with nobody behind has no one to tell of its opaque pixels, so they never wake it.
  const bool tells = spans.has_nodes_behind();
  bool last = false;
  while (!last) {
    last = job.finished();
    // Once every node in front has ended its spans nothing can arrive: no timeout is needed.
    const std::chrono::microseconds timeout = spans.fronts_done() ? kNoTimeout : settings.poll;
    job.wait(timeout, tells ? std::max<int64_t>(1, settings.threshold - opaque)
                            : std::numeric_limits<int64_t>::max());
    comm.work(ProtocolWork::Polls, 1);
    const double t0 = clock();
    job.locked([&] {
      while (std::optional<Message> m = comm.try_receive(kSpanTag))
        spans.take(comm, *m, &shared, job.dark_flags());
    });
    if (tells) opaque += job.take_new_opaque(rows);
    if (opaque >= settings.threshold) {
      opaque = 0;
      spans.scan_and_send(comm, shared, rows);  // with what a relay has to forward
      rows.clear();
    } else {
      spans.forward(comm);  // a relay passes on what it learnt without waiting for a scan
    }
    busy += clock() - t0;
  }
}

NodeFrameResult run_node_frame(Communicator& comm, const FrameContext& ctx,
                               const DirectSendPlan& plan, const std::vector<int64_t>& bricks,
                               const NodeFrameSettings& settings,
                               const std::function<double()>& clock,
                               const std::function<void()>& while_rendering) {
  const int node = comm.rank();
  SL_CHECK_LT(node, plan.node_count());
  SL_CHECK_GE(settings.threshold, 1);
  NodeFrameResult out;
  NodeFrameTimes& t = out.times;
  t.start = clock();
  TileImage shared(plan.bounding[size_t(node)]);
  // Receives for this frame's fragments and tiles are posted before rendering, so nodes that
  // finish early send to a receiver that is ready and their transfers overlap everything else.
  const DirectSendOptions& options = settings.direct_send;
  const CompositingStrategy& strategy = *settings.compositing;
  const std::unique_ptr<NodeCompositing> compositing = strategy.begin_node(comm, plan, options);
  if (node == options.master) strategy.begin_master(comm, plan, options);
  std::optional<SpanExchange> spans;
  if (settings.occlusion)
    spans.emplace(plan, node, settings.propagation, ctx.params.lod_transmittance());
  {
    NodeRenderJob job(ctx, bricks, shared, settings.threads, settings.schedule,
                      bounding_behind(plan, node));
    if (while_rendering) while_rendering();
    if (spans && !spans->alone())
      exchange_while_rendering(job, comm, *spans, shared, settings, clock, t.occlusion_busy);
    out.work = job.join();
  }
  t.render_end = clock();
  if (spans) spans->finish(comm);

  // Late spans can save nothing now, but their senders wait for them to be received.
  compositing->run(comm, shared, spans ? &*spans : nullptr,
                   [&](CompositingStep step) {
                     if (settings.on_step) settings.on_step(step);
                     if (step == CompositingStep::TileComplete &&
                         !compositing->image().rect().empty())
                       t.tile_done = clock();
                   },
                   out.direct_send);
  if (node == options.master) {
    out.frame = strategy.assemble(comm, plan, options, out.direct_send);
    t.frame_end = clock();
  }
  if (spans) drain_spans(comm, *spans);
  comm.wait_sent();
  if (spans) out.spans = spans->counters();
  out.tile = compositing->image();
  return out;
}

}  // namespace sortlast
