#pragma once
namespace roomtrace {
double peak_rss_mb();     // high-water mark of resident memory of this process
double now_seconds();     // steady clock
}
