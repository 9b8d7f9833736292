"""
The graph the reference output in ``reference/`` was captured from (see reference/README.md).

Node ``/reference_publisher`` publishes at 10 Hz: ``/chatter`` String ``hello N``, ``/value``
Float32 -12.5, ``/cmd_vel`` Twist, ``/point`` PointStamped, ``/image_small`` 2x3 rgb8 (bytes
0..17), ``/image_big`` 84x84 mono8 zeros (both with sensor-data QoS, as camera images are) and
``/diagnostics``; it also serves ``/reset`` (std_srvs/srv/Trigger). Prints ``ready`` once up.
Run it as ``python reference_graph.py``; it stops on SIGINT.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Twist
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Float32, String
from std_srvs.srv import Trigger

PUBLISH_PERIOD_S = 0.1


class ReferencePublisher(Node):
    """Publish the reference topics at 10 Hz and answer ``/reset``."""

    def __init__(self):
        super().__init__('reference_publisher')
        self.count = 0
        self.chatter = self.create_publisher(String, 'chatter', 10)
        self.value = self.create_publisher(Float32, 'value', 10)
        self.cmd_vel = self.create_publisher(Twist, 'cmd_vel', 10)
        self.point = self.create_publisher(PointStamped, 'point', 10)
        self.image_small = self.create_publisher(Image, 'image_small', qos_profile_sensor_data)
        self.image_big = self.create_publisher(Image, 'image_big', qos_profile_sensor_data)
        self.diagnostics = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_service(Trigger, 'reset', self.on_reset)
        self.create_timer(PUBLISH_PERIOD_S, self.publish)

    def on_reset(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Answer a reset request."""
        self.count = 0
        response.success = True
        response.message = 'reset'
        return response

    def publish(self) -> None:
        """Publish one message on every topic."""
        self.count += 1
        stamp = self.get_clock().now().to_msg()
        self.chatter.publish(String(data=f'hello {self.count}'))
        self.value.publish(Float32(data=-12.5))
        twist = Twist()
        twist.linear.x = 0.2
        twist.angular.z = -0.5
        self.cmd_vel.publish(twist)
        point = PointStamped()
        point.header.stamp = stamp
        point.header.frame_id = 'camera'
        point.point.x = -37.0
        self.point.publish(point)
        small = Image(height=2, width=3, encoding='rgb8', is_bigendian=0, step=9,
                      data=bytes(range(18)))
        small.header.stamp = stamp
        small.header.frame_id = 'camera_optical'
        self.image_small.publish(small)
        big = Image(height=84, width=84, encoding='mono8', is_bigendian=0, step=84,
                    data=bytes(84 * 84))
        big.header.stamp = stamp
        self.image_big.publish(big)
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name='line_error_monitor: tracking', message='ok',
            hardware_id='sim', values=[KeyValue(key='rmse_px', value='41.2'),
                                       KeyValue(key='count', value='1200')])
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = stamp
        self.diagnostics.publish(diagnostics)


def main() -> None:
    """Run the publisher until SIGINT."""
    rclpy.init()
    node = ReferencePublisher()
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
