#include "kernel/node_frame.h"

#include <algorithm>

#include "kernel/error.h"

namespace sortlast {

void exchange_while_rendering(RenderProgress& job, Communicator& comm, SpanExchange& spans,
                              TileImage& shared, const NodeFrameSettings& settings,
                              const std::function<double()>& clock, double& busy) {
  int64_t opaque = 0;
  RowMask rows(shared.rect().y0, shared.rect().y1);  // where the `opaque` pixels are
  bool last = false;
  while (!last) {
    last = job.finished();
    job.wait(settings.poll, std::max<int64_t>(1, settings.threshold - opaque));
    comm.work(ProtocolWork::Polls, 1);
    const double t0 = clock();
    job.locked([&] {
      while (std::optional<Message> m = comm.try_receive(kSpanTag)) spans.take(comm, *m, &shared);
    });
    opaque += job.take_new_opaque(rows);
    if (opaque >= settings.threshold) {
      opaque = 0;
      spans.scan_and_send(comm, shared, rows);
      rows.clear();
    }
    busy += clock() - t0;
  }
}

namespace {

// Takes the span messages that have arrived (rendering is over: they only end the exchange);
// true if there was one.
bool take_arrived_spans(Communicator& comm, SpanExchange& spans) {
  bool any = false;
  while (!spans.fronts_done()) {
    std::optional<Message> m = comm.try_receive(kSpanTag);
    if (!m) break;
    spans.take(comm, *m, nullptr);
    any = true;
  }
  return any;
}

}  // namespace

void receive_tile_fragments(Communicator& comm, TileCompositor& tile, SpanExchange* spans,
                            DirectSendCounters& counters) {
  PollBackoff backoff;
  while (!receive_available_fragments(comm, tile, counters)) {
    if (spans && take_arrived_spans(comm, *spans)) {
      backoff.reset();
      continue;
    }
    comm.await(kFragmentTag, backoff);
  }
}

void drain_spans(Communicator& comm, SpanExchange& spans) {
  while (!spans.fronts_done()) spans.take(comm, comm.receive(kSpanTag), nullptr);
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
  TileCompositor tile(plan, node);
  post_fragment_receives(comm, tile, options);
  if (node == options.master) post_tile_receives(comm, plan);
  std::optional<SpanExchange> spans;
  if (settings.occlusion) spans.emplace(plan, node);
  {
    NodeRenderJob job(ctx, bricks, shared, settings.threads);
    if (while_rendering) while_rendering();
    if (spans && !spans->alone())
      exchange_while_rendering(job, comm, *spans, shared, settings, clock, t.occlusion_busy);
    out.work = job.join();
  }
  t.render_end = clock();
  if (spans) spans->finish(comm);

  send_fragments(comm, plan, shared, options, out.direct_send);
  // Late spans can save nothing now, but their senders wait for them to be received.
  receive_tile_fragments(comm, tile, spans ? &*spans : nullptr, out.direct_send);
  if (!tile.tile().empty()) t.tile_done = clock();
  send_tile(comm, tile, options, out.direct_send);
  if (node == options.master) {
    out.frame = assemble_frame(comm, plan, out.direct_send);
    t.frame_end = clock();
  }
  if (spans) drain_spans(comm, *spans);
  comm.wait_sent();
  if (spans) out.spans = spans->counters();
  out.tile = tile.image();
  return out;
}

}  // namespace sortlast
