"""Reads an `aim` recording with the MCAP project's own Python reader
(`pip install mcap mcap-protobuf-support`), decoding every protobuf channel
from the schema in the file alone (no .proto files), and prints the message
count per schema and one decoded example of each. Liveliness channels are
schemaless JSON."""
import json, sys
from collections import Counter
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

path = sys.argv[1]
counts, examples, decoder = Counter(), {}, DecoderFactory()
with open(path, 'rb') as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        if channel.message_encoding == 'json':
            name, value = 'json (liveliness)', json.loads(message.data)
        else:
            name = schema.name
            value = decoder.decoder_for(channel.message_encoding, schema)(message.data)
        counts[name] += 1
        examples.setdefault(name, (channel.topic, ' '.join(str(value).split())[:90]))
    summary = reader.get_summary()
print(f'{path}: {sum(counts.values())} messages decoded, '
      f'{len(summary.channels)} channels, {len(summary.schemas)} schemas, '
      f'{len(summary.chunk_indexes)} chunks')
for name, n in sorted(counts.items()):
    topic, text = examples[name]
    print(f'{n:8d}  {name:24s} {topic}: {text}')
