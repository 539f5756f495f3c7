// The shard map of a datagen job: one cell per shard, done / running / dead / queued.
// The console reports counts (committed, running, queued) and the dead letters by shard id, so dead cells sit at
// their ids and the others are laid out in id order: done first (the farm hands shards out in order), then
// running, then queued (shards not yet picked up, or pending a retry).

export type ShardState = "done" | "running" | "dead" | "queued";

export interface JobFigures {
  shards?: number | null;
  shards_committed?: number | null;
  dead_letters?: { shard_id: number; reason?: string | null; error?: string | null; attempts?: number | null }[];
  farm?: { shards_done?: number; shards_dead?: number; running?: number; queued?: number } | null;
}

export function shardStates(job: JobFigures): ShardState[] {
  const n = Math.max(0, Math.floor(job.shards ?? 0));
  const states: ShardState[] = new Array<ShardState>(n).fill("queued");
  const dead = new Set<number>();
  for (const d of job.dead_letters ?? []) {
    if (Number.isInteger(d.shard_id) && d.shard_id >= 0 && d.shard_id < n) dead.add(d.shard_id);
  }
  for (const id of dead) states[id] = "dead";
  const done = Math.max(job.shards_committed ?? 0, job.farm?.shards_done ?? 0);
  let running = job.farm?.running ?? 0;
  let toMark = Math.min(done, n - dead.size);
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
