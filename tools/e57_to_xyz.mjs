// Reads an E57 with the independent web-e57 reader and prints its XYZ text (x y z [r g b]
// per point, poses applied, invalid points left out). node --experimental-wasm-modules.
import { readFileSync } from "fs";
import { convertE57 } from "web-e57";
process.stdout.write(convertE57(new Uint8Array(readFileSync(process.argv[2])), "XYZ"));
