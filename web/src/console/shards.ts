// The shard map of a datagen job: one cell per shard, done / running / dead / queued.
// The console lists the shard ids: committed (done) and dead from storage and the farm's bookkeeping, running from
// the farm's in-flight set; each cell is drawn at its id. Pushed counts may run ahead of the last ids seen (a shard
// committed between two fetches): the extra done cells are the lowest queued ids until the next ids arrive. A job
// without ids (an older console) is drawn from the counts alone, in id order.

export type ShardState = "done" | "running" | "dead" | "queued";

export interface ShardIds { done?: number[] | null; running?: number[] | null; dead?: number[] | null }

export interface JobFigures {
  shards?: number | null;
  shards_committed?: number | null;
  dead_letters?: { shard_id: number; reason?: string | null; error?: string | null; attempts?: number | null }[];
  farm?: { shards_done?: number; shards_dead?: number; running?: number; queued?: number } | null;
  shard_ids?: ShardIds | null;
}

function validIds(ids: readonly number[] | null | undefined, n: number): number[] {
  return (ids ?? []).filter((id) => Number.isInteger(id) && id >= 0 && id < n);
}

export function shardStates(job: JobFigures): ShardState[] {
  const n = Math.max(0, Math.floor(job.shards ?? 0));
  const states: ShardState[] = new Array<ShardState>(n).fill("queued");
  const deadIds = [...validIds(job.shard_ids?.dead, n), ...validIds((job.dead_letters ?? []).map((d) => d.shard_id), n)];
  for (const id of deadIds) states[id] = "dead";
  const done = Math.max(job.shards_committed ?? 0, job.farm?.shards_done ?? 0);
  if (job.shard_ids) {
    const doneIds = validIds(job.shard_ids.done, n);
    for (const id of doneIds) states[id] = "done"; // committed wins over an older dead letter
    for (const id of validIds(job.shard_ids.running, n)) if (states[id] === "queued") states[id] = "running";
    let ahead = done - doneIds.length;
    for (let i = 0; i < n && ahead > 0; i++) {
      if (states[i] === "queued") { states[i] = "done"; ahead -= 1; }
    }
    return states;
  }
  let running = job.farm?.running ?? 0;
  let toMark = Math.min(done, n - new Set(deadIds).size);
  for (let i = 0; i < n && (toMark > 0 || running > 0); i++) {
    if (states[i] === "dead") continue;
    if (toMark > 0) {
      states[i] = "done";
      toMark -= 1;
    } else if (running > 0) {
      states[i] = "running";
      running -= 1;
    }
  }
  return states;
}

/** Merge the ids a push brings into those known: done and dead only grow (commits are immutable), running is the
 * farm's current set. */
export function mergeShardIds(known: ShardIds | null | undefined, pushed: ShardIds | null | undefined): ShardIds | null {
  if (!pushed) return known ?? null;
  const done = new Set([...(known?.done ?? []), ...(pushed.done ?? [])]);
  const dead = new Set([...(known?.dead ?? []), ...(pushed.dead ?? [])].filter((id) => !done.has(id)));
  const running = (pushed.running ?? []).filter((id) => !done.has(id));
  const sort = (ids: Iterable<number>): number[] => [...ids].sort((a, b) => a - b);
  return { done: sort(done), dead: sort(dead), running: sort(running) };
}

export function countStates(states: readonly ShardState[]): Record<ShardState, number> {
  const out: Record<ShardState, number> = { done: 0, running: 0, dead: 0, queued: 0 };
  for (const s of states) out[s] += 1;
  return out;
}

/** Fraction of poses committed (0..1): poses when known, else shards. */
export function jobProgress(job: { poses?: number | null; poses_committed?: number | null; shards?: number | null;
  shards_committed?: number | null; manifest_status?: string | null; farm?: { poses_done?: number } | null }): number {
  if (job.manifest_status === "complete") return 1;
  const poses = job.poses ?? 0;
  if (poses > 0) {
    const done = Math.max(job.poses_committed ?? 0, job.farm?.poses_done ?? 0);
    return Math.min(1, done / poses);
  }
  const shards = job.shards ?? 0;
  return shards > 0 ? Math.min(1, (job.shards_committed ?? 0) / shards) : 0;
}
