// Joining the databases of the shards of one build (docs/database.md, "Shards").
#pragma once

#include "database/database.h"

#include <string>
#include <vector>

namespace fastcal::database {

// Joins shard databases into one at out_path (written with `write`); throws
// std::invalid_argument for no inputs, std::runtime_error unless they come from the same
// model, layout, temperatures and options (build_options_json up to its "shard" field)
// and agree bit for bit where they overlap, or if out_path exists and !overwrite; the
// message names the identity field that differs (model_sha256, layout_sha256 (layout and
// temperatures), the number of actuators, the build option that differs, or the shard
// count N of "k/N"). Unless allow_incomplete, also refuses an incomplete set: entries
// still pending after the merge (a shard missing or unfinished), naming the count and
// the shards k/N that are not among the inputs. The result's shard is "1/1" and its
// build_options_json records how many inputs were merged.
// Before writing, removes the temporary files of killed writes of out_path
// (RemoveStaleTemporaries) and returns their paths (empty: none).
std::vector<std::string> MergeDatabases(const std::vector<std::string>& inputs, const std::string& out_path, bool overwrite,
                                        const WriteOptions& write = {}, bool allow_incomplete = false);

}  // namespace fastcal::database
